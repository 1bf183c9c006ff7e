"""``mpo eval`` and ``mpo crossplay``: the paper's evaluation as commands.

    mpo eval attacker=runs/a defender=scripted --episodes 1000
    mpo crossplay mpo=runs/a ppo=runs/b maddpg=runs/c --out crossplay/

Seats are explained in ``learner.app.cli.seats``."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from learner.app.cli.seats import SEATS_HELP, build_seats, check_seats, match_flags, named_items
from learner.app.cli.types import non_negative_int, pixels, positive_int
from learner.contract.config import ConfigError


def add_parsers(sub) -> None:
    ev = sub.add_parser(
        "eval",
        help="play N episodes between chosen sides; success rates with 95 %% intervals",
        description="Play episodes between sides (runs, checkpoints, scripted) and report "
        "each agent's success rate with its Wilson 95 % interval, outcomes and mean return.",
        epilog=SEATS_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ev.add_argument("seats", nargs="+", metavar="SEAT=SIDE")
    match_flags(ev)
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


COMMANDS = ("eval", "crossplay")


def run(args: argparse.Namespace) -> int:
    from learner.eval.matchup import SideError

    try:
        if args.command == "eval":
            return cmd_eval(args)
        return cmd_crossplay(args)
    except SideError as err:
        raise ConfigError(str(err)) from None


def cmd_eval(args: argparse.Namespace) -> int:
    from learner.eval.parallel import Match, play_matches

    env, env_config, seats = build_seats(args.seats, args.others, args.env, args.member)
    check_seats(env, env_config, seats)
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
    write_json(args.out, report)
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


def write_json(path: Path, data: dict[str, Any]) -> None:
    from learner.service.rundir import atomic_write_bytes

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, json.dumps(data, indent=2).encode())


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
            check_seats(env, env_config, m.sides)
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
    write_json(args.out / "crossplay.json", data)
    table = crossplay.to_markdown(cp)
    (args.out / "crossplay.md").write_text(table)
    crossplay.heatmap(cp, args.out / "crossplay.png", args.size)
    print(table)
    print(f"written: {args.out}/crossplay.md, crossplay.json, crossplay.png")
    return 0
