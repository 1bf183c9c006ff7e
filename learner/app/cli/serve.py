"""``mpo export`` and ``mpo serve``: a run's policies outside the run.

    mpo export RUN|CHECKPOINT --out DIR
    mpo serve EXPORT_DIR|RUN [--address ADDR] [--replicas N | --autoscale MIN:MAX]
              [--host H] [--port P] [--token-file F]
              [--tls-cert CERT --tls-key KEY | --tls-self-signed]

``export`` writes one ONNX file per policy with its metadata (``learner.serve.export``)
and the run's token (``DIR/token``, mode 0600). ``serve`` deploys them with Ray Serve
(``learner.serve.app``) on an embedded local Ray, or on the cluster at ``--address``,
and serves ``mpo.v1.Policy/Act`` and ``grpc.health.v1`` until SIGINT or SIGTERM; then
it drains (health NOT_SERVING, calls in flight finished) and removes the application.
With ``--tls-cert`` and ``--tls-key`` (PEM) the front serves TLS, as the learner's server
does with ``runtime.tls_cert``; ``--tls-self-signed`` makes a pair at start for the
loopback names and ``--host``, its certificate in ``DIR/tls/cert.pem`` for clients to trust.
"""

from __future__ import annotations

import argparse
import signal
import threading
from pathlib import Path

from learner.app.cli.types import positive_float, positive_int
from learner.contract.config import ConfigError

COMMANDS = ("export", "serve")


def add_parsers(sub) -> None:
    ex = sub.add_parser(
        "export",
        help="a run's policies as ONNX files (actor only) with their metadata",
        description="Write one ONNX file per policy of the run (observation in; the "
        "deterministic action and the distribution parameters out), its metadata in the "
        "model and in a JSON file beside it, an export.json index and the run's token.",
    )
    ex.add_argument("source", type=Path, metavar="RUN|CHECKPOINT")
    ex.add_argument("--out", type=Path, required=True, help="the export folder")

    sv = sub.add_parser(
        "serve",
        help="serve exported policies over gRPC (Act) with Ray Serve",
        description="Serve the exported policies of EXPORT_DIR (or of RUN, exported to "
        "RUN/export first) with Ray Serve behind a gRPC front: mpo.v1.Policy/Act with the "
        "run's token, and grpc.health.v1. Runs until SIGINT or SIGTERM.",
    )
    sv.add_argument("source", type=Path, metavar="EXPORT_DIR|RUN")
    sv.add_argument("--address", help="Ray cluster address (auto: the running cluster)")
    sv.add_argument("--host", default="127.0.0.1", help="the front's interface (127.0.0.1)")
    sv.add_argument("--port", type=int, default=50061, help="the front's port (50061; 0: any)")
    sv.add_argument("--token-file", type=Path, help="the token (default: DIR/token)")
    sv.add_argument("--replicas", type=positive_int, default=1, help="policy replicas (1)")
    sv.add_argument(
        "--autoscale",
        metavar="MIN:MAX",
        help="Serve's autoscaling between MIN and MAX replicas (overrides --replicas)",
    )
    sv.add_argument(
        "--target-ongoing-requests",
        type=positive_float,
        default=2.0,
        help="with --autoscale: requests in flight per replica Serve aims at (2)",
    )
    sv.add_argument("--threads", type=positive_int, default=1, help="onnxruntime threads (1)")
    sv.add_argument("--tls-cert", type=Path, help="PEM certificate: the front serves TLS")
    sv.add_argument("--tls-key", type=Path, help="PEM private key of --tls-cert")
    sv.add_argument(
        "--tls-self-signed",
        action="store_true",
        help="TLS with a self-signed pair made at start (for loopback and --host); "
        "clients trust DIR/tls/cert.pem",
    )
    sv.add_argument(
        "--linger",
        type=positive_float,
        default=2.0,
        help="seconds a draining server still answers while its health says NOT_SERVING (2)",
    )


def run(args: argparse.Namespace) -> int:
    if args.command == "export":
        return cmd_export(args)
    return cmd_serve(args)


def _export(source: Path, out: Path) -> dict:
    from learner.app.job import run_token
    from learner.eval.matchup import SideError
    from learner.serve.export import export_run
    from learner.service.rundir import atomic_write_bytes

    try:
        index = export_run(source, out)
    except SideError as err:
        raise ConfigError(str(err)) from None
    run_dir = source if source.is_dir() else source.parent.parent
    atomic_write_bytes(out / "token", run_token(run_dir).encode(), mode=0o600)
    return index


def cmd_export(args: argparse.Namespace) -> int:
    index = _export(args.source, args.out)
    for pid, entry in index["policies"].items():
        print(f"{pid:<16} {entry['kind']:<12} {args.out / entry['file']}")
    print(
        f"exported {len(index['policies'])} policies of {index['env']} "
        f"(v{index['weights_version']}) to {args.out}"
    )
    return 0


def _autoscaling(args: argparse.Namespace) -> dict | None:
    if args.autoscale is None:
        return None
    from learner.service.autoscale import parse_range

    try:
        lo, hi = parse_range(args.autoscale)
    except ValueError as err:
        raise ConfigError(f"--autoscale: {err}") from None
    return {
        "min_replicas": lo,
        "max_replicas": hi,
        "initial_replicas": lo,
        "target_ongoing_requests": args.target_ongoing_requests,
    }


def _check_tls_flags(args: argparse.Namespace) -> None:
    if args.tls_self_signed and (args.tls_cert or args.tls_key):
        raise ConfigError("--tls-self-signed: not with --tls-cert / --tls-key")
    if bool(args.tls_cert) != bool(args.tls_key):
        raise ConfigError("--tls-cert: TLS needs both --tls-cert and --tls-key")


def _tls(args: argparse.Namespace, folder: Path):
    """The front's ``TlsPair`` and the certificate clients trust, or (None, None)."""
    from learner.serve.tls import read_pair, write_self_signed

    if args.tls_self_signed:
        return write_self_signed(folder, args.host)
    if args.tls_cert:
        return read_pair(args.tls_cert, args.tls_key), args.tls_cert
    return None, None


def cmd_serve(args: argparse.Namespace) -> int:
    from learner.serve.export import INDEX
    from learner.serve.policies import read_bundle

    _check_tls_flags(args)
    folder = args.source
    if (folder / "config.yaml").exists() and not (folder / INDEX).exists():
        folder = folder / "export"
        _export(args.source, folder)
    if not (folder / INDEX).exists():
        raise ConfigError(f"{args.source}: neither an export folder nor a run directory")
    token_file = args.token_file or folder / "token"
    if not token_file.exists():
        raise ConfigError(f"no token: {token_file} is missing (give --token-file)")
    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port: expected 0-65535, got {args.port}")
    autoscaling = _autoscaling(args)
    tls, cert_path = _tls(args, folder)
    bundle = read_bundle(folder)

    import ray

    from learner.serve import app as serve_app
    from learner.service.ray_init import init_ray

    started = init_ray(args.address, dashboard=False)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        application = serve_app.application(
            bundle,
            token_file.read_text().strip(),
            host=args.host,
            port=args.port,
            replicas=args.replicas,
            autoscaling=autoscaling,
            threads=args.threads,
            linger=args.linger,
            tls=tls,
        )
        port = serve_app.deploy(application)
        scale = f"autoscale {args.autoscale}" if autoscaling else f"{args.replicas} replica(s)"
        scheme = f"TLS, certificate {cert_path}" if tls else "plain TCP"
        print(
            f"serving {', '.join(bundle.models)} on {args.host}:{port} ({scale}; {scheme}; "
            f"token: {token_file}); SIGINT or SIGTERM to stop",
            flush=True,
        )
        stop.wait()
        print("draining ...", flush=True)
        serve_app.undeploy()
    finally:
        if started:
            ray.shutdown()
    return 0
