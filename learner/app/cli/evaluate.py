"""``mpo eval``, ``mpo crossplay`` and ``mpo plot``: the paper's evaluation as commands.

    mpo eval attacker=runs/a defender=scripted --episodes 1000
    mpo crossplay mpo=runs/a ppo=runs/b maddpg=runs/c --out crossplay/
    mpo plot curves mpo='runs/paper/usv_methods/mpo-*' ppo='runs/paper/usv_methods/ppo-*'
    mpo plot trajectory attacker=runs/a defender=runs/b --out traj.png
    mpo plot video runs/a --out episode.gif

A *seat* ``SEAT=SIDE`` puts a side in a seat: SEAT is an agent (``attacker``), a kind
(``striker``: every striker) or ``all``; SIDE is ``scripted``, a run directory (its latest
checkpoint) or a checkpoint file. A bare SIDE means ``all=SIDE``; seats nobody names get
``--others`` (default ``scripted``). More specific seats win: agent over kind over all.
"""

from __future__ import annotations

import argparse
import glob
import json
import time
from pathlib import Path
from typing import Any

from learner.app.cli.types import non_negative_int, pixels, positive_int
from learner.contract.config import ConfigError


def _match_flags(p: argparse.ArgumentParser, episodes: bool = True) -> None:
    p.add_argument("--env", help="the env (default: the one the runs were trained on)")
    p.add_argument(
        "--others",
        default="scripted",
        metavar="SIDE",
        help="who plays the seats nobody names (default scripted)",
    )
    p.add_argument("--seed", type=non_negative_int, default=0, help="match seed (default 0)")
    p.add_argument(
        "--member",
        type=non_negative_int,
        default=0,
        help="population member of the runs that plays (default 0)",
    )
    if episodes:
        p.add_argument(
            "--episodes", type=positive_int, default=1000, help="episodes (default 1000)"
        )
        p.add_argument(
            "--workers",
            type=positive_int,
            default=None,
            help="parallel Ray workers (default: the CPU count; 1: no Ray)",
        )


def add_parsers(sub) -> None:
    ev = sub.add_parser(
        "eval",
        help="play N episodes between chosen sides; success rates with 95 %% intervals",
        description="Play episodes between sides (runs, checkpoints, scripted) and report "
        "each agent's success rate with its Wilson 95 % interval, outcomes and mean return.",
        epilog=__doc__.split("\n\n")[2].replace("``", ""),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ev.add_argument("seats", nargs="+", metavar="SEAT=SIDE")
    _match_flags(ev)
    ev.add_argument("--out", type=Path, default=Path("eval.json"), help="JSON file (eval.json)")

    cp = sub.add_parser(
        "crossplay",
        help="the cross-play matrix of the paper's Tables 2 and 3",
        description="Row method's attacker (blue striker) against the column method's "
        "defender (red goalie), other agents scripted; 'scripted' is added as a row and a "
        "column. Writes crossplay.md, crossplay.json and crossplay.png to --out.",
    )
    cp.add_argument("methods", nargs="+", metavar="NAME=RUN")
    cp.add_argument("--env", help="the env (default: the one the runs were trained on)")
    cp.add_argument("--row-agent", help="the row agent (usv: attacker, soccer: blue_striker)")
    cp.add_argument("--col-agent", help="the column agent (usv: defender, soccer: red_goalie)")
    cp.add_argument("--episodes", type=positive_int, default=1000, help="episodes per cell (1000)")
    cp.add_argument("--seed", type=non_negative_int, default=0)
    cp.add_argument("--member", type=non_negative_int, default=0)
    cp.add_argument("--workers", type=positive_int, default=None)
    cp.add_argument("--out", type=Path, default=Path("crossplay"), help="folder (crossplay/)")
    cp.add_argument("--size", type=pixels, default=(800, 640), help="heatmap pixels (800x640)")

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
    _match_flags(tr, episodes=False)
    tr.add_argument(
        "--episode", type=non_negative_int, default=0, help="episode index of the match"
    )
    tr.add_argument("--out", type=Path, default=Path("trajectory.png"))
    tr.add_argument("--size", type=pixels, default=(800, 800))
    tr.add_argument("--title", default="")
    vi = kinds.add_parser("video", help="one episode rendered offscreen, as a GIF")
    vi.add_argument("seats", nargs="+", metavar="SEAT=SIDE")
    _match_flags(vi, episodes=False)
    vi.add_argument("--episode", type=non_negative_int, default=0)
    vi.add_argument("--out", type=Path, default=Path("episode.gif"))
    vi.add_argument("--fps", type=positive_int, default=10, help="GIF frames per second (10)")
    vi.add_argument("--every", type=positive_int, default=2, help="keep every Nth frame (2)")


COMMANDS = ("eval", "crossplay", "plot")


def run(args: argparse.Namespace) -> int:
    from learner.eval.matchup import SideError

    try:
        if args.command == "eval":
            return cmd_eval(args)
        if args.command == "crossplay":
            return cmd_crossplay(args)
        if args.plot == "curves":
            return cmd_curves(args)
        return cmd_episode_plot(args)
    except SideError as err:
        raise ConfigError(str(err)) from None


# -- seats -------------------------------------------------------------------


def parse_seats(items: list[str]) -> list[tuple[str, str]]:
    out = []
    for item in items:
        seat, sep, side = item.partition("=")
        if not sep or "/" in seat or not seat:
            seat, side = "all", item
        if not side:
            raise ConfigError(f"{item!r}: expected SEAT=SIDE (e.g. attacker=runs/a)")
        out.append((seat, side))
    return out


def build_seats(items: list[str], others: str, env_name: str | None, member: int):
    """``(env, env_config, {agent: Side})`` from the command's seats."""
    import envs
    from learner.eval.matchup import load_side, resolve_env

    pairs = parse_seats(items)
    cache: dict[str, Any] = {}

    def side(spec: str):
        if spec not in cache:
            cache[spec] = load_side(spec, member)
        return cache[spec]

    named = {seat: side(spec) for seat, spec in pairs}
    default = side(others)
    env, env_config = resolve_env({**named, "--others": default}, env_name)
    try:
        envs.validate_name(env)
        instance = envs.make(env, **env_config)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    try:
        agents = list(instance.possible_agents)
        kind = getattr(instance, "agent_kind", lambda a: a)
        kinds = {a: kind(a) for a in agents}
    finally:
        instance.close()
    for seat in named:
        if seat != "all" and seat not in agents and seat not in kinds.values():
            raise ConfigError(
                f"seat {seat!r}: not an agent or kind of {env}; agents: {', '.join(agents)}; "
                f"kinds: {', '.join(sorted(set(kinds.values())))}; or 'all'"
            )
    seats = {}
    for agent in agents:
        for key in (agent, kinds[agent], "all"):
            if key in named:
                seats[agent] = named[key]
                break
        else:
            seats[agent] = default
    return env, env_config, seats


def _check_seats(env: str, env_config: dict[str, Any], seats) -> None:
    """Fail here, with one line, before any worker starts."""
    import envs
    from learner.eval.matchup import seat_policies

    instance = envs.make(env, **env_config)
    try:
        seat_policies(instance, seats)
    finally:
        instance.close()


# -- mpo eval ------------------------------------------------------------------


def cmd_eval(args: argparse.Namespace) -> int:
    from learner.eval.parallel import Match, play_matches

    env, env_config, seats = build_seats(args.seats, args.others, args.env, args.member)
    _check_seats(env, env_config, seats)
    start = time.perf_counter()
    (tallies,) = play_matches(
        [Match(env, env_config, seats, args.episodes, args.seed)], args.workers
    )
    seconds = time.perf_counter() - start
    report = {
        "env": env,
        "episodes": args.episodes,
        "seed": args.seed,
        "seconds": seconds,
        "agents": {a: {"side": seats[a].label, **tallies[a].summary()} for a in seats},
    }
    print(format_eval(report))
    _write_json(args.out, report)
    print(f"written: {args.out}")
    return 0


def format_eval(report: dict[str, Any]) -> str:
    lines = [
        f"{report['env']}: {report['episodes']} episodes, seed {report['seed']}, "
        f"{report['seconds']:.1f} s"
    ]
    lines.append(f"{'agent':<14}{'success':>9}  {'95 % CI':<15}{'return':>8}  side / outcomes")
    for agent, r in report["agents"].items():
        lo, hi = r["ci95"]
        outcomes = ", ".join(f"{k or '-'} {v}" for k, v in r["outcomes"].items())
        lines.append(
            f"{agent:<14}{100 * r['success_rate']:8.1f}%  [{100 * lo:4.1f}, {100 * hi:4.1f}]   "
            f"{r['return_mean']:8.3f}  {r['side']}  ({outcomes})"
        )
    return "\n".join(lines)


def _write_json(path: Path, data: dict[str, Any]) -> None:
    from learner.service.rundir import atomic_write_bytes

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, json.dumps(data, indent=2).encode())


def named_items(items: list[str], wanted: str) -> list[tuple[str, str]]:
    """``NAME=VALUE`` arguments as pairs, each name once (split at the first ``=``)."""
    pairs: list[tuple[str, str]] = []
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name or not value:
            raise ConfigError(f"{item!r}: expected {wanted}")
        if name in dict(pairs):
            raise ConfigError(f"{name!r}: named twice")
        pairs.append((name, value))
    return pairs


# -- mpo crossplay -------------------------------------------------------------


def cmd_crossplay(args: argparse.Namespace) -> int:
    import envs
    from learner.contract.stats import SCRIPTED
    from learner.eval import crossplay
    from learner.eval.matchup import Side, load_side, resolve_env
    from learner.eval.parallel import play_matches

    methods: dict[str, Side] = {}
    for name, spec in named_items(args.methods, "NAME=RUN (e.g. mpo=runs/a)"):
        if name == SCRIPTED and spec != SCRIPTED:
            raise ConfigError("'scripted' is the name of the scripted players; pick another")
        methods[name] = load_side(spec, args.member)
    env, env_config = resolve_env(methods, args.env)
    instance = envs.make(env, **env_config)
    agents = list(instance.possible_agents)
    instance.close()
    row, col = crossplay.duel_agents(env, agents, args.row_agent, args.col_agent)
    cells, matches = crossplay.matches(
        methods, env, env_config, agents, row, col, args.episodes, args.seed
    )
    for m in matches:  # the diagonal holds every method in both seats: check those
        if m.sides[row] is m.sides[col]:
            _check_seats(env, env_config, m.sides)
    start = time.perf_counter()
    results = play_matches(matches, args.workers)
    names = list(dict.fromkeys([r for r, _ in cells]))
    cp = crossplay.Crossplay(env, row, col, names, args.episodes, args.seed)
    for (r, c), tallies in zip(cells, results, strict=True):
        cp.cells.setdefault(r, {})[c] = tallies[row].summary()
    args.out.mkdir(parents=True, exist_ok=True)
    data = cp.to_dict()
    data["sides"] = {n: (methods[n].label if n in methods else SCRIPTED) for n in names}
    data["seconds"] = time.perf_counter() - start
    _write_json(args.out / "crossplay.json", data)
    table = crossplay.to_markdown(cp)
    (args.out / "crossplay.md").write_text(table)
    crossplay.heatmap(cp, args.out / "crossplay.png", args.size)
    print(table)
    print(f"written: {args.out}/crossplay.md, crossplay.json, crossplay.png")
    return 0


# -- mpo plot --------------------------------------------------------------------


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


def cmd_episode_plot(args: argparse.Namespace) -> int:
    import envs
    from learner.eval.matchup import rollout

    env, env_config, seats = build_seats(args.seats, args.others, args.env, args.member)
    video = args.plot == "video"
    instance = envs.make(
        env, **({**env_config, "render_mode": "rgb_array"} if video else env_config)
    )
    try:
        if not video and not hasattr(instance, "positions"):
            raise ConfigError(f"plot trajectory: env {env} has no positions() to plot")
        frames: list = []
        paths: dict[str, list] = {a: [] for a in instance.possible_agents}
        step = [0]

        def record(e) -> None:
            if video:
                if step[0] % args.every == 0:
                    frames.append(e.render())
            else:
                for agent, xy in e.positions().items():
                    paths[agent].append(xy)
            step[0] += 1

        outcome = rollout(instance, seats, env, args.seed, args.episode, record)
        layout = instance.plot_layout() if hasattr(instance, "plot_layout") else {}
    finally:
        instance.close()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    summary = ", ".join(f"{a}: {seats[a].label} -> {outcome.get(a, '?')}" for a in seats)
    if video:
        from learner.eval.plots import write_gif

        write_gif(frames, args.out, args.fps)
        print(f"written: {args.out} ({len(frames)} frames; {summary})")
        return 0
    from learner.eval.plots import plot_trajectory

    title = args.title or f"{env} episode {args.episode} (seed {args.seed})\n{summary}"
    plot_trajectory({a: p for a, p in paths.items() if p}, layout, args.out, args.size, title=title)
    print(f"written: {args.out} ({summary})")
    return 0
