"""Scoring rates of the scripted soccer players, by matchup, over seeded episodes.

A matchup names the scripted players; every other player stands still (action 0).
Episode ``k`` uses ``reset(seed=seed + k)`` for the env and the players.

    python benchmarks/scripted_soccer.py                     # 100 episodes per matchup
    python benchmarks/scripted_soccer.py --episodes 300 --out /tmp/scripted_soccer.json
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path
from typing import Any

from envs.soccer import AGENTS, SoccerEnv, make_scripted

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "scripted_soccer.json"

MATCHUPS = {
    "blue_striker_alone": ("blue_striker",),
    "blue_striker_vs_red_goalie": ("blue_striker", "red_goalie"),
    "red_striker_vs_blue_goalie": ("red_striker", "blue_goalie"),
    "all_scripted": AGENTS,
}


def play(scripted: tuple[str, ...], episodes: int, seed: int) -> dict[str, Any]:
    """Outcomes of ``episodes`` episodes with the ``scripted`` players."""
    env = SoccerEnv()
    players = {a: make_scripted(a) for a in scripted}
    outcomes: Counter[str] = Counter()
    steps = 0
    start = time.perf_counter()
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        for p in players.values():
            p.reset(seed=seed + k)
        infos: dict[str, dict] = {}
        while env.agents:
            actions = {a: players[a](obs[a]) if a in players else 0 for a in AGENTS}
            obs, _, _, _, infos = env.step(actions)
            steps += 1
        outcomes[infos["blue_striker"]["outcome"]] += 1
    seconds = time.perf_counter() - start
    env.close()
    return {
        "scripted": list(scripted),
        "episodes": episodes,
        "blue_goals": outcomes["scored"],
        "red_goals": outcomes["conceded"],
        "timeouts": outcomes["timeout"],
        "blue_rate": outcomes["scored"] / episodes,
        "red_rate": outcomes["conceded"] / episodes,
        "mean_steps": steps / episodes,
        "steps_per_s": steps / seconds,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--matchups", nargs="+", default=list(MATCHUPS), choices=list(MATCHUPS))
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)

    results = [{"matchup": m, **play(MATCHUPS[m], args.episodes, args.seed)} for m in args.matchups]
    header = (
        f"{'matchup':<28} {'episodes':>8} {'blue %':>7} {'red %':>6} {'steps':>6} {'steps/s':>8}"
    )
    print(header)
    for r in results:
        print(
            f"{r['matchup']:<28} {r['episodes']:>8} {100 * r['blue_rate']:>7.1f} "
            f"{100 * r['red_rate']:>6.1f} {r['mean_steps']:>6.0f} {r['steps_per_s']:>8.0f}"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"results": results}, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
