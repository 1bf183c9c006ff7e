"""``mpo``: the command line.

    mpo train [--serial] [--env usv] [--algo mpo] [--scenes M] [--steps N] ...

Flags override the ``--config`` YAML file, which overrides the defaults of
``learner.contract.config.TrainConfig``. Every value is validated before anything runs;
a bad one ends the command with one line naming it (exit code 2).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path
from typing import Any

import yaml

from learner.app.cli import evaluate as cli_eval
from learner.app.cli import scene as scene_cli
from learner.app.cli.types import non_negative_float, non_negative_int, positive_int
from learner.contract.config import ALGOS, ConfigError, TrainConfig, merge


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mpo",
        description="MPO: multi-agent PPO over many parallel MuJoCo scenes.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    train = sub.add_parser(
        "train",
        help="train policies (default: USV duel, MPO, on an embedded local Ray)",
        description="Train policies. Without --serial: a learner service and one Ray actor "
        "per scene (an embedded local Ray unless --address). With --serial: everything "
        "in this process.",
    )
    train.add_argument("--serial", action="store_true", help="run in one process, without Ray")
    train.add_argument("--env", help="usv, soccer or gym:<id> (default usv)")
    train.add_argument("--algo", choices=ALGOS, help="mpo (default), ippo or maddpg")
    train.add_argument(
        "--scenes",
        type=positive_int,
        help="M parallel scenes (default: 4 serial, the CPU count distributed)",
    )
    train.add_argument("--steps", type=positive_int, help="budget in env steps (default 1,000,000)")
    train.add_argument("--seed", type=non_negative_int, help="run seed (default 0)")
    train.add_argument("--out", type=Path, help="run directory (default runs/<env>-<algo>-s<seed>)")
    train.add_argument("--config", type=Path, help="YAML file of TrainConfig settings")
    train.add_argument(
        "--resume",
        type=Path,
        metavar="DIR",
        help="continue the run in DIR from its last checkpoint",
    )
    train.add_argument(
        "--eval-episodes",
        type=non_negative_int,
        help="evaluation episodes per agent at the start and the end",
    )
    train.add_argument(
        "--address",
        help="Ray cluster address (auto: the running cluster); default: an embedded local Ray",
    )
    train.add_argument(
        "--learner-gpus",
        type=non_negative_float,
        metavar="N",
        help="GPUs for the learner actor (its torch device becomes cuda)",
    )
    train.add_argument("--device", default="cpu", help="torch device of the learner (cpu, cuda)")
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    train.add_argument(
        "--autoscale",
        metavar="MIN:MAX",
        help="distributed: scene workers follow the cluster's free CPUs, between MIN and MAX "
        "(re-decided every runtime.autoscale_interval seconds; it overrides mpo scale)",
    )
    status = sub.add_parser("status", help="the live state of a running distributed run")
    status.add_argument("--run", type=Path, required=True, metavar="DIR", help="its run directory")
    status.add_argument("--json", action="store_true", help="print the status as JSON")
    scale = sub.add_parser("scale", help="add or remove scene workers of a running run")
    scale.add_argument("--run", type=Path, required=True, metavar="DIR", help="its run directory")
    scale.add_argument(
        "--scenes", type=non_negative_int, required=True, help="wanted scene workers"
    )
    cli_eval.add_parsers(sub)
    scene_cli.add_parser(sub)
    _no_abbreviations(parser)
    return parser


def _no_abbreviations(parser: argparse.ArgumentParser) -> None:
    """A misspelt flag is an error, never a prefix of another (``--scene`` is not ``--scenes``)."""
    parser.allow_abbrev = False
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                _no_abbreviations(child)


def _client(run: Path):
    from learner.contract.client import LearnerClient

    address, token = run / "learner_address", run / "token"
    if not address.exists() or not token.exists():
        raise ConfigError(f"--run: {run} has no running learner (no learner_address or token)")
    return LearnerClient(address.read_text().strip(), token.read_text().strip())


def _rpc(call):
    import grpc

    try:
        return call()
    except grpc.RpcError as err:
        raise ConfigError(
            f"--run: the learner did not answer ({err.code().name}: {err.details()})"
        ) from None


def cmd_status(args: argparse.Namespace) -> int:
    from google.protobuf.json_format import MessageToDict

    client = _client(args.run)
    s = _rpc(lambda: client.status(timeout=5))
    if args.json:
        import json

        data = MessageToDict(
            s, preserving_proto_field_name=True, always_print_fields_with_no_presence=True
        )
        print(json.dumps(data, indent=2))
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
        f"buffered {s.episodes_buffered}  lost {s.episodes_lost}  "
        f"abandoned {s.episodes_abandoned}"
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
        print(
            f"  {w.worker_id:<12} episodes {w.episodes:>7}  restarts {w.restarts}  "
            f"seen {w.last_seen_seconds_ago:.1f}s ago{on}"
        )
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


def load_config(args: argparse.Namespace) -> TrainConfig:
    data: dict[str, Any] = {}
    if args.resume is not None:
        path = args.resume / "config.yaml"
        if not path.exists():
            raise ConfigError(f"--resume: {args.resume} has no config.yaml (not a run directory)")
        data = yaml.safe_load(path.read_text()) or {}
    if args.config is not None:
        if not args.config.exists():
            raise ConfigError(f"--config: no such file {args.config}")
        try:
            loaded = yaml.safe_load(args.config.read_text()) or {}
        except yaml.YAMLError as err:
            where = getattr(err, "problem_mark", None)
            at = f" (line {where.line + 1}, column {where.column + 1})" if where else ""
            raise ConfigError(f"--config: {args.config} is not valid YAML{at}") from None
        if not isinstance(loaded, dict):
            raise ConfigError(f"--config: {args.config} must hold a mapping of settings")
        data = merge(data, loaded)
    flags = {
        "env": args.env,
        "algo": args.algo,
        "scenes": args.scenes,
        "steps": args.steps,
        "seed": args.seed,
        "eval_episodes": args.eval_episodes,
    }
    data = merge(data, {k: v for k, v in flags.items() if v is not None})
    if args.learner_gpus is not None:
        if args.serial:
            raise ConfigError("--learner-gpus: the serial mode has no learner actor; use --device")
        data = merge(data, {"runtime": {"learner_gpus": args.learner_gpus}})
    data = _autoscale(args, data)
    if "scenes" not in data and not args.serial:
        data["scenes"] = os.cpu_count() or 1
    return TrainConfig.from_dict(data).with_algo_defaults()


def _autoscale(args: argparse.Namespace, data: dict[str, Any]) -> dict[str, Any]:
    """``--autoscale MIN:MAX`` into ``runtime.autoscale_min/max``; the run starts at MIN
    scene workers unless ``--scenes`` (or the config) says how many, within the range."""
    if args.autoscale is None:
        return data
    from learner.service.autoscale import parse_range

    if args.serial:
        raise ConfigError("--autoscale: the serial mode has no scene workers to scale")
    try:
        lo, hi = parse_range(args.autoscale)
    except ValueError as err:
        raise ConfigError(f"--autoscale: {err}") from None
    data = merge(data, {"runtime": {"autoscale_min": lo, "autoscale_max": hi}})
    scenes = data.setdefault("scenes", lo)
    if isinstance(scenes, int) and not lo <= scenes <= hi:
        raise ConfigError(f"--scenes: {scenes} is outside --autoscale {lo}:{hi}")
    return data


def default_out(cfg: TrainConfig) -> Path:
    """``runs/<env>-<algo>-s<seed>``, or with ``-2``, ``-3``, ... if that one is taken."""
    name = cfg.env.replace(":", "-").replace("/", "-")
    base = Path("runs") / f"{name}-{cfg.algo}-s{cfg.seed}"
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def check_device(device: str, serial: bool) -> None:
    if not re.fullmatch(r"cpu|cuda(:\d+)?", device):
        raise ConfigError(f"--device: expected cpu, cuda or cuda:N, got {device!r}")
    if serial and device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise ConfigError(f"--device: {device} asked for, but torch sees no CUDA device")


def cmd_train(args: argparse.Namespace) -> int:
    check_device(args.device, args.serial)
    cfg = load_config(args)
    out = args.resume or args.out or default_out(cfg)
    if args.resume is None and (out / "checkpoints" / "latest.pt").exists():
        raise ConfigError(f"--out: {out} already holds a run; use --resume {out} or another --out")
    common = {
        "resume": args.resume is not None,
        "device": args.device,
        "progress": not args.no_progress,
    }
    if args.serial:
        from learner.app.serial import SerialTrainer
        from learner.app.summary import format_summary

        summary = SerialTrainer(cfg, out, **common).train()
    else:
        from learner.app.distributed import launch
        from learner.app.summary import format_summary

        summary = launch(cfg, out, address=args.address, **common)
    print(format_summary(summary))
    print(f"run directory: {out}  (learning curve: {out / 'learning_curve.png'})")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "train":
            return cmd_train(args)
        if args.command == "status":
            return cmd_status(args)
        if args.command == "scale":
            return cmd_scale(args)
        if args.command in cli_eval.COMMANDS:
            return cli_eval.run(args)
        if args.command == "scene":
            return scene_cli.run(args)
    except ConfigError as err:
        print(f"mpo {args.command}: error: {err}", file=sys.stderr)
        return 2
    parser.error(f"unknown command {args.command}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
