"""``mpo status``, ``mpo scale`` and ``mpo checkpoint``: the operator's calls to a running
distributed run. They read the learner's address and the run's operator token
(``operator_token``, mode 0600) from its run directory; the scene token (``token``) is
refused on the control calls."""

from __future__ import annotations

import argparse
from pathlib import Path

from learner.app.cli.types import non_negative_int
from learner.contract.config import ConfigError


def add_parsers(sub) -> None:
    status = sub.add_parser("status", help="the live state of a running distributed run")
    status.add_argument("--run", type=Path, required=True, metavar="DIR", help="its run directory")
    status.add_argument("--json", action="store_true", help="print the status as JSON")
    scale = sub.add_parser("scale", help="add or remove scene workers of a running run")
    scale.add_argument("--run", type=Path, required=True, metavar="DIR", help="its run directory")
    scale.add_argument(
        "--scenes", type=non_negative_int, required=True, help="wanted scene workers"
    )
    ckpt = sub.add_parser("checkpoint", help="make a running run write a checkpoint now")
    ckpt.add_argument("--run", type=Path, required=True, metavar="DIR", help="its run directory")


def _client(run: Path):
    from learner.contract.client import ADDRESS_FILE, OPERATOR_TOKEN_FILE, LearnerClient

    address, token = run / ADDRESS_FILE, run / OPERATOR_TOKEN_FILE
    if not address.exists():
        raise ConfigError(f"--run: {run} has no running learner (no {ADDRESS_FILE})")
    try:
        secret = token.read_text().strip()
    except OSError as err:
        why = err.strerror
        raise ConfigError(f"--run: cannot read its operator token {token}: {why}") from None
    if not secret:
        raise ConfigError(f"--run: the operator token {token} is empty")
    return LearnerClient(address.read_text().strip(), secret)


def _rpc(call):
    import grpc

    try:
        return call()
    except grpc.RpcError as err:
        raise ConfigError(
            f"--run: the learner did not answer ({err.code().name}: {err.details()})"
        ) from None


def _int64s_as_numbers(msg, data: dict) -> dict:
    """``data`` (``MessageToDict(msg)``) with its 64-bit integers as JSON numbers, not the
    strings of protobuf's JSON mapping: ``mpo status --json`` is read by scripts."""
    from google.protobuf.descriptor import FieldDescriptor as F  # noqa: N817

    wide = {F.TYPE_INT64, F.TYPE_UINT64, F.TYPE_SINT64, F.TYPE_FIXED64, F.TYPE_SFIXED64}
    for field in msg.DESCRIPTOR.fields:
        name, value = field.name, getattr(msg, field.name)
        if name not in data:
            continue
        entry = field.message_type
        if entry is not None and entry.GetOptions().map_entry:
            inner = entry.fields_by_name["value"]
            for key in data[name]:
                if inner.message_type is not None:
                    _int64s_as_numbers(value[key], data[name][key])
                elif inner.type in wide:
                    data[name][key] = int(data[name][key])
        elif entry is not None:
            many = field.is_repeated
            pairs = zip(value, data[name], strict=True) if many else [(value, data[name])]
            for m, d in pairs:
                _int64s_as_numbers(m, d)
        elif field.type in wide:
            many = field.is_repeated
            data[name] = [int(v) for v in data[name]] if many else int(data[name])
    return data


def cmd_status(args: argparse.Namespace) -> int:
    from google.protobuf.json_format import MessageToDict

    client = _client(args.run)
    s = _rpc(lambda: client.status(timeout=5))
    if args.json:
        import json

        data = MessageToDict(
            s, preserving_proto_field_name=True, always_print_fields_with_no_presence=True
        )
        print(json.dumps(_int64s_as_numbers(s, data), indent=2))
        return 0
    print(
        f"version {s.version}  trained {s.trained_env_steps:,}/{s.budget:,} env steps  "
        f"{s.steps_per_second:,.0f} steps/s  lag {s.mean_policy_lag:.2f}  "
        f"{'done' if s.done else 'running'}"
    )
    print(
        f"episodes: received {s.episodes_received}  trained {s.episodes_trained}  "
        f"stale {s.episodes_stale}  rejected {s.episodes_rejected}  "
        f"duplicate {s.episodes_duplicate}  overflow {s.episodes_overflow}  "
        f"buffered {s.episodes_buffered}  in the update {s.episodes_training}  "
        f"lost {s.episodes_lost}  "
        f"abandoned {s.episodes_abandoned}"
    )
    c = s.credits
    print(
        f"flow control: {c.streams} credit streams, {c.outstanding} episode slots out "
        f"({c.reserve_steps} steps each), {c.waiting} waiting; waits {c.waits} "
        f"({c.wait_seconds:.1f} s); promised {c.episodes_promised}, unpromised "
        f"{c.episodes_unpromised}; env steps thrown away: stale {s.env_steps_stale:,}, "
        f"overflow {s.env_steps_overflow:,}"
    )
    if s.rejected_by_reason:
        print("rejected: " + ", ".join(f"{k} {v}" for k, v in sorted(s.rejected_by_reason.items())))
    for pid in sorted(s.policy_return):
        print(
            f"  {pid:<20} return {s.policy_return[pid]:8.2f}  "
            f"success {100 * s.policy_success.get(pid, 0.0):5.1f}%"
        )
    print(f"scene workers (target {s.target_scenes}):")
    for w in sorted(s.workers, key=lambda w: w.worker_id):
        where = s.placement.get(w.worker_id)
        on = f"  node {where.node_id[:8]} pid {where.pid}" if where else ""
        on += "  (removed)" if w.removed else ""
        if w.failed:
            print(f"  {w.worker_id:<12} FAILED after {w.restarts} restarts: {w.failed}")
            continue
        credit = f"  credit {w.credit} (waited {w.credit_waits}x, {w.credit_wait_seconds:.1f}s)"
        print(
            f"  {w.worker_id:<12} episodes {w.episodes:>7}  restarts {w.restarts}  "
            f"seen {w.last_seen_seconds_ago:.1f}s ago{credit}{on}"
        )
    if s.ratings:
        best = sorted(s.ratings.items(), key=lambda kv: -kv[1])
        print("league Elo: " + ", ".join(f"{p} {r:.0f}" for p, r in best[:8]))
    if "learner" in s.placement:
        where = s.placement["learner"]
        print(f"learner: node {where.node_id[:8]} host {where.hostname} pid {where.pid}")
    for r in s.removed:
        played = "did not answer" if r.episodes < 0 else f"played {r.episodes} pushed {r.pushed}"
        print(
            f"removed {r.worker_id}: last episode {r.last_episode}  ({played}, "
            f"abandoned {r.abandoned})"
        )
    return 0


def cmd_scale(args: argparse.Namespace) -> int:
    client = _client(args.run)
    reply = _rpc(lambda: client.scale(args.scenes))
    print(f"scene workers: target {reply.target_scenes} (the driver starts or stops them)")
    return 0


def cmd_checkpoint(args: argparse.Namespace) -> int:
    client = _client(args.run)
    reply = _rpc(lambda: client.checkpoint())
    print(f"checkpoint of version {reply.version}: {reply.path}")
    return 0


COMMANDS = {"status": cmd_status, "scale": cmd_scale, "checkpoint": cmd_checkpoint}


def run(args: argparse.Namespace) -> int:
    return COMMANDS[args.command](args)
