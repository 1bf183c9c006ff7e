"""Does MPO learn the USV duel? Train with M scenes, then play 1000 episodes each:
the learned attacker against the scripted defender, the learned defender against the
scripted attacker, and the scripted pair as the bar to beat.

    python benchmarks/learn_usv.py                          # M = 4, 4M env steps, serial
    python benchmarks/learn_usv.py --steps 500000 --scripted-opponents 0.5 --out /tmp/l.json

Prints a table and writes JSON (budget, wall-clock, the success rates with Wilson 95 %
intervals, and a lean learning curve: at most ``CURVE_POINTS`` of its rows, in the columns
``lean_curve`` keeps; the full curve, every column of every update, stays in the run
directory's ``metrics.jsonl``, whose path the JSON gives). Runs in one process (``mpo
train --serial``'s trainer), so its wall-clock is that of one core for acting and
learning alike.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path
from typing import Any

from learner.app.serial import SerialTrainer
from learner.contract.config import TrainConfig
from learner.eval.evaluate import evaluate
from learner.eval.matchup import wilson

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "learn_usv.json"
CURVE_POINTS = 200  # rows of the curve kept in the JSON, at most
CURVE_KEYS = ("updates", "charts/env_steps", "time")  # per row
POLICY_KEYS = (  # per policy, "<pid>/<key>"
    "charts/episodic_return",
    "charts/success_rate",
    "losses/entropy",
    "charts/learning_rate",
)


def lean_curve(rows: list[dict[str, Any]], metrics: str, points: int = CURVE_POINTS) -> dict:
    """A run's learning curve (its ``metrics.jsonl`` rows, one per update) as the results
    JSON keeps it: every k-th row from the first, and the last, at most ``points`` rows, one
    list per column (``None`` where a row lacks it), the columns ``CURVE_KEYS`` and, per
    policy, ``POLICY_KEYS``; the values as logged."""
    every = max(1, math.ceil(len(rows) / max(1, points - 1)))
    picked = rows[::every]
    if rows and picked[-1] is not rows[-1]:
        picked.append(rows[-1])
    pids = sorted(
        {k.split("/")[0] for r in rows for k in r if k.endswith("/charts/episodic_return")}
    )
    keys = [*CURVE_KEYS, *(f"{pid}/{key}" for pid in pids for key in POLICY_KEYS)]
    which = "all" if every == 1 else f"rows 1, {1 + every}, {1 + 2 * every}, ... and the last"
    return {
        "metrics": metrics,
        "note": f"{which} of the {len(rows)} rows of {metrics} (one per update), in these "
        "columns; that file has every row and every column",
        "rows": len(rows),
        "every": every,
        "series": {k: [r.get(k) for r in picked] for k in keys if any(k in r for r in rows)},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4_000_000)
    parser.add_argument("--scenes", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument(
        "--scripted-opponents",
        type=float,
        default=0.0,
        help="fraction of training episodes against a scripted player",
    )
    parser.add_argument("--algo", default="mpo")
    parser.add_argument("--run", type=Path, default=Path("runs/bench-learn-usv"))
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --run to the new --steps budget (its linear "
        "learning-rate schedule restarts from the fraction already done)",
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()

    cfg = TrainConfig.from_dict(
        {
            "env": "usv",
            "algo": args.algo,
            "scenes": args.scenes,
            "steps": args.steps,
            "seed": args.seed,
            "eval_episodes": 0,
            "league": {"scripted_ratio": args.scripted_opponents},
        }
    ).with_algo_defaults()
    start = time.perf_counter()
    trainer = SerialTrainer(cfg, args.run, resume=args.resume, progress=True)
    before = trainer.wall
    trainer.train()
    train_seconds = trainer.wall
    print(
        f"training wall-clock {train_seconds:.0f} s ({train_seconds - before:.0f} s this call, "
        f"{time.perf_counter() - start:.0f} s with the evaluations)"
    )
    mapping = trainer.problem.mapping
    learned = evaluate("usv", {}, mapping, trainer.algo.actor_weights(), args.episodes, args.seed)
    scripted = evaluate("usv", {}, mapping, None, args.episodes, args.seed)

    rows = []
    print(
        f"\nUSV duel, {args.algo}, M = {args.scenes}, {trainer.env_steps:,} env steps, "
        f"{train_seconds / 60:.1f} min training, {args.episodes} eval episodes per side"
    )
    print(f"{'side (vs scripted other)':<26}{'learned':>18}{'scripted':>18}  learned better?")
    for agent in ("attacker", "defender"):
        cells = []
        for res in (learned[agent], scripted[agent]):
            lo, hi = wilson(res["successes"], res["episodes"])
            res["wilson95"] = [lo, hi]
            cells.append(f"{100 * res['success_rate']:6.1f}% [{100 * lo:4.1f},{100 * hi:5.1f}]")
        better = learned[agent]["wilson95"][0] > scripted[agent]["wilson95"][1]
        print(f"{agent:<26}{cells[0]:>18}{cells[1]:>18}  {'yes' if better else 'no'}")
        rows.append(
            {
                "agent": agent,
                "learned": learned[agent],
                "scripted": scripted[agent],
                "learned_better": better,
            }
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "config": cfg.to_dict(),
                "env_steps": trainer.env_steps,
                "train_seconds": train_seconds,
                "machine": {
                    "python": platform.python_version(),
                    "cpus": os.cpu_count(),
                },
                "results": rows,
                "curve": lean_curve(trainer.run.metrics(), str(args.run / "metrics.jsonl")),
            },
            indent=1,
        )
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
