"""``mpo plot``: learning curves over seeds, a trajectory plot, an episode video.

mpo plot curves mpo='runs/paper/usv_methods/mpo-*' ppo='runs/paper/usv_methods/ppo-*'
mpo plot trajectory attacker=runs/a defender=runs/b --out traj.png
mpo plot video runs/a --out episode.mp4        (or .gif; --format says it without the name)"""

from __future__ import annotations

import argparse
import glob
from pathlib import Path

from learner.app.cli.seats import build_seats, match_flags, named_items
from learner.app.cli.types import non_negative_int, pixels, positive_int
from learner.contract.config import ConfigError
from learner.eval.video import FORMATS


def add_parser(sub) -> None:
    pl = sub.add_parser("plot", help="learning curves, a trajectory plot, an episode video")
    kinds = pl.add_subparsers(dest="plot", required=True, metavar="WHAT")
    cu = kinds.add_parser(
        "curves",
        help="return and success rate vs env steps and wall-clock, mean over seeds",
        description="One line per LABEL: the mean over its runs (comma-separated run "
        "directories or globs), the min-max band shaded.",
    )
    cu.add_argument("groups", nargs="+", metavar="LABEL=RUN[,RUN...]")
    cu.add_argument("--out", type=Path, default=Path("curves.png"))
    cu.add_argument("--size", type=pixels, default=(1600, 900), help="pixels (1600x900)")
    cu.add_argument("--smooth", type=positive_int, default=5, help="rolling mean over N updates")
    cu.add_argument("--title", default="")
    cu.add_argument(
        "--x",
        default="env_steps,time",
        help="x axes, comma-separated: env_steps, time (wall-clock), updates (env_steps,time)",
    )
    tr = kinds.add_parser("trajectory", help="both boats' paths of one episode, seen from above")
    tr.add_argument("seats", nargs="+", metavar="SEAT=SIDE")
    match_flags(tr, episodes=False)
    tr.add_argument(
        "--episode", type=non_negative_int, default=0, help="episode index of the match"
    )
    tr.add_argument("--out", type=Path, default=Path("trajectory.png"))
    tr.add_argument("--size", type=pixels, default=(800, 800))
    tr.add_argument("--title", default="")
    vi = kinds.add_parser(
        "video",
        help="one episode rendered offscreen with its HUD, as MP4 (H.264) or GIF",
        description="The format is the output's extension (.mp4 or .gif), or --format.",
    )
    vi.add_argument("seats", nargs="+", metavar="SEAT=SIDE")
    match_flags(vi, episodes=False)
    vi.add_argument("--episode", type=non_negative_int, default=0)
    vi.add_argument("--out", type=Path, default=None, help="the file (default episode.mp4)")
    vi.add_argument("--format", choices=FORMATS, default=None, help="mp4 or gif (by --out)")
    vi.add_argument(
        "--fps", type=positive_int, default=None, help="frames per second (default: real time)"
    )
    vi.add_argument("--every", type=positive_int, default=2, help="keep every Nth frame (2)")
    vi.add_argument("--size", type=pixels, default=None, help="WIDTHxHEIGHT (the env's)")
    vi.add_argument("--no-hud", action="store_true", help="frames without the HUD")


def run(args: argparse.Namespace) -> int:
    from learner.eval.matchup import SideError

    try:
        if args.plot == "curves":
            return cmd_curves(args)
        if args.plot == "video":
            return cmd_video(args)
        return cmd_trajectory(args)
    except SideError as err:
        raise ConfigError(str(err)) from None


def expand_runs(spec: str) -> list[Path]:
    runs: list[Path] = []
    for part in spec.split(","):
        hits = sorted(glob.glob(part)) if any(ch in part for ch in "*?[") else [part]
        for hit in hits:
            path = Path(hit)
            if not (path / "metrics.jsonl").exists():
                raise ConfigError(f"{hit}: no metrics.jsonl (not a run directory)")
            runs.append(path)
    if not runs:
        raise ConfigError(f"{spec!r}: matches no run directory")
    return runs


def cmd_curves(args: argparse.Namespace) -> int:
    from learner.eval.plots import plot_curves
    from learner.service.rundir import RunDir

    groups: dict[str, list] = {}
    for label, spec in named_items(args.groups, "LABEL=RUN[,RUN...]"):
        groups[label] = [RunDir(p, tensorboard=False).metrics() for p in expand_runs(spec)]
        if not any(groups[label]):
            raise ConfigError(f"{label}: its runs have no metrics yet")
    from learner.eval.plots import X_AXES

    xs = tuple(x.strip() for x in args.x.split(",") if x.strip())
    bad = [x for x in xs if x not in X_AXES]
    if bad or not xs:
        raise ConfigError(f"--x: unknown axis {bad or args.x!r}; choose from {', '.join(X_AXES)}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    plot_curves(groups, args.out, args.size, args.smooth, args.title, xs)
    print(f"written: {args.out}")
    return 0


def video_out(out: Path | None, fmt: str | None) -> tuple[Path, str]:
    """The file and format of ``mpo plot video``: ``--out`` and ``--format`` must agree; a
    missing extension takes the format's, a missing ``--out`` is ``episode.<format>``."""
    from learner.eval.video import video_format

    if out is None:
        out = Path(f"episode.{fmt or 'mp4'}")
    elif not out.suffix and fmt is not None:
        out = out.with_suffix(f".{fmt}")
    try:
        return out, video_format(out, fmt)
    except ValueError as err:
        raise ConfigError(f"--out: {err}") from None


def cmd_video(args: argparse.Namespace) -> int:
    from learner.eval.recording import record_episode
    from learner.eval.video import write_video

    out, fmt = video_out(args.out, args.format)  # before anything plays
    env, env_config, seats = build_seats(args.seats, args.others, args.env, args.member)
    rec = record_episode(
        env,
        env_config,
        seats,
        args.seed,
        args.episode,
        every=args.every,
        hud=not args.no_hud,
        size=args.size,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    write_video(rec.frames, out, args.fps or rec.fps, fmt)
    summary = ", ".join(f"{a}: {seats[a].label} -> {rec.outcome.get(a, '?')}" for a in seats)
    print(f"written: {out} ({fmt}, {len(rec.frames)} frames, {rec.steps} steps; {summary})")
    return 0


def cmd_trajectory(args: argparse.Namespace) -> int:
    import envs
    from learner.eval.matchup import rollout

    env, env_config, seats = build_seats(args.seats, args.others, args.env, args.member)
    instance = envs.make(env, **env_config)
    try:
        if not hasattr(instance, "positions"):
            raise ConfigError(f"plot trajectory: env {env} has no positions() to plot")
        paths: dict[str, list] = {a: [] for a in instance.possible_agents}

        def record(e, actions: dict, ending: dict) -> None:
            for agent, xy in e.positions().items():
                paths[agent].append(xy)

        outcome = rollout(instance, seats, env, args.seed, args.episode, record)
        layout = instance.plot_layout() if hasattr(instance, "plot_layout") else {}
    finally:
        instance.close()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    summary = ", ".join(f"{a}: {seats[a].label} -> {outcome.get(a, '?')}" for a in seats)
    from learner.eval.plots import plot_trajectory

    title = args.title or f"{env} episode {args.episode} (seed {args.seed})\n{summary}"
    plot_trajectory({a: p for a, p in paths.items() if p}, layout, args.out, args.size, title=title)
    print(f"written: {args.out} ({summary})")
    return 0
