"""Does MPO learn the USV duel? Train with M scenes, then play 1000 episodes each:
the learned attacker against the scripted defender, the learned defender against the
scripted attacker, and the scripted pair as the bar to beat.

    python benchmarks/learn_usv.py                          # M = 4, 4M env steps, serial
    python benchmarks/learn_usv.py --steps 500000 --scripted-opponents 0.5 --out /tmp/l.json

Prints a table and writes JSON (budget, wall-clock, the success rates with Wilson 95 %
intervals, and the learning curve rows). Runs in one process (``mpo train --serial``'s
trainer), so its wall-clock is that of one core for acting and learning alike.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere

from learner.app.serial import SerialTrainer  # noqa: E402
from learner.contract.config import TrainConfig  # noqa: E402
from learner.eval.evaluate import evaluate  # noqa: E402
from learner.eval.matchup import wilson  # noqa: E402

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "learn_usv.json"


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
            "scripted_opponents": args.scripted_opponents,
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
                    "cpus": __import__("os").cpu_count(),
                },
                "results": rows,
                "curve": trainer.run.metrics(),
            },
            indent=1,
        )
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
