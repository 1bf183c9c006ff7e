"""``mpo train``: its flags, the config they build (flags over the ``--config`` YAML file
over ``TrainConfig``'s defaults, every value validated before anything runs) and the run."""

from __future__ import annotations

import argparse
import os
import re
from pathlib import Path
from typing import Any

import yaml

from learner.app.cli.types import non_negative_float, non_negative_int, positive_int
from learner.contract.config import ALGOS, ConfigError, TrainConfig, merge
from learner.contract.tuned import with_tuned


def add_parser(sub) -> None:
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
    train.add_argument("--steps", type=positive_int, help="budget in env steps (default 3,000,000)")
    train.add_argument(
        "--time-limit",
        type=non_negative_float,
        metavar="SECONDS",
        help="stop after this many seconds of training, or at --steps, whichever comes first",
    )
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
        "--video-every",
        type=non_negative_int,
        metavar="ROUNDS",
        help="an evaluation video per side to TensorBoard every ROUNDS rounds (default 0: off)",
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
    train.add_argument(
        "--learner-ranks",
        type=positive_int,
        metavar="N",
        help="processes the PPO update is spread over, data parallel (default 1; "
        "each takes --learner-gpus GPUs)",
    )
    train.add_argument("--device", default="cpu", help="torch device of the learner (cpu, cuda)")
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    train.add_argument(
        "--no-tuned",
        action="store_true",
        help="TrainConfig's defaults alone, without the env's tuned settings "
        "(learner/contract/tuned.py; soccer has some)",
    )
    train.add_argument(
        "--autoscale",
        metavar="MIN:MAX",
        help="distributed: scene workers follow the cluster's free CPUs, between MIN and MAX "
        "(re-decided every runtime.autoscale_interval seconds; it overrides mpo scale)",
    )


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
        "time_limit": args.time_limit,
        "seed": args.seed,
        "eval_episodes": args.eval_episodes,
        "video_every": args.video_every,
    }
    data = merge(data, {k: v for k, v in flags.items() if v is not None})
    if args.learner_gpus is not None:
        if args.serial:
            raise ConfigError("--learner-gpus: the serial mode has no learner actor; use --device")
        data = merge(data, {"runtime": {"learner_gpus": args.learner_gpus}})
    if args.learner_ranks is not None:
        if args.serial:
            raise ConfigError("--learner-ranks: the serial mode has no learner actor")
        data = merge(data, {"runtime": {"learner_ranks": args.learner_ranks}})
    data = _autoscale(args, data)
    applied: dict[str, Any] = {}
    if args.resume is None:  # a resumed run's config.yaml holds every setting already
        if getattr(args, "no_tuned", False):
            data["tuned"] = False
        data, applied = with_tuned(data)
    data.pop("tuned", None)
    args.tuned_applied = applied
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


def _flat(settings: dict[str, Any], prefix: str = "") -> str:
    """``a.b=1, c=2`` of nested settings."""
    parts = []
    for key, value in settings.items():
        if isinstance(value, dict):
            parts.append(_flat(value, f"{prefix}{key}."))
        else:
            parts.append(f"{prefix}{key}={value}")
    return ", ".join(parts)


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


def what_stays_off(cfg: TrainConfig) -> list[str]:
    """Lines for the parts of MPO that ``cfg`` turns on but that would never act in its
    run: a league with no two sides to set apart, a selector with no donor."""
    from learner.algo.selector import can_borrow
    from learner.contract.problem import build_problem
    from learner.service.league_play import league_never_seats

    if cfg.algo == "maddpg":
        return []
    problem = build_problem(cfg)
    notes = []
    never = league_never_seats(cfg, problem.mapping)
    if never:
        notes.append(
            f"league: never seats a snapshot: {never}; every episode is the newest "
            "policies against each other"
        )
    elif cfg.league.enabled and cfg.league.start_env_steps > 0:
        notes.append(
            f"league: from {cfg.league.start_env_steps:,} env steps trained "
            "(league.start_env_steps); before, the newest policies play each other"
        )
    kinds = {pid: spec.kind for pid, spec in problem.specs.items()}
    snapshots = cfg.league.enabled and never is None
    if cfg.algo == "mpo" and cfg.selector.enabled:
        if not can_borrow(kinds, snapshots, cfg.selector):
            notes.append(
                "selector: no donor (one policy per kind and no league snapshot to borrow "
                "from): each policy trains on its own trajectories alone"
            )
        elif not can_borrow(kinds, False, cfg.selector):
            notes.append(
                "selector: its donors are the league's snapshots alone (one policy per "
                "kind): it borrows nothing before the league's first snapshot"
            )
    return notes


def cmd_train(args: argparse.Namespace) -> int:
    check_device(args.device, args.serial)
    cfg = load_config(args)
    if args.tuned_applied:
        print(f"{cfg.env}: tuned settings (--no-tuned: none): {_flat(args.tuned_applied)}")
    for note in what_stays_off(cfg):
        print(note)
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


def run(args: argparse.Namespace) -> int:
    return cmd_train(args)
