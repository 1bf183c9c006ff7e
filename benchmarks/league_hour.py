"""The default distributed ``mpo train`` (USV duel, MPO, the self-play league) for at most
an hour, then evaluated against the scripted players, whose success rates are the bar.

    python benchmarks/league_hour.py                         # pure self-play league
    python benchmarks/league_hour.py --scripted-ratio 0.2    # scripted players mixed in
    python benchmarks/league_hour.py --no-league             # the control: newest vs newest
    python benchmarks/league_hour.py --league-start 0        # the league from the first step

Runs ``mpo train --steps N --time-limit SECONDS --eval-episodes E`` from the repository root
(everything else at its defaults), then reads the run's ``summary.json`` (the final
evaluation: each learned agent against the scripted others, and the scripted players
themselves, on the same seeded start states) and its ``metrics.jsonl`` (the evaluation
curve during training, ``eval/<agent>/success_rate`` over ``eval_every_episodes`` episodes).
The bar: the learned agent's Wilson 95 % lower bound above the scripted player's rate in
its seat. "First crossed" is the first evaluation point during training whose rate is at
or above the scripted rate (those points are ``eval_every_episodes`` episodes each, so
noisy). Prints a table and writes JSON (``--out``); nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import envs
from learner.eval.curves import eval_curve, first_crossing

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "league_hour.json"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=55.0, help="training time limit")
    parser.add_argument("--steps", type=int, default=50_000_000, help="env-step budget")
    parser.add_argument("--episodes", type=int, default=1000, help="final evaluation, per side")
    parser.add_argument("--scripted-ratio", type=float, default=0.0, help="league.scripted_ratio")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-league", action="store_true", help="league.enabled: false")
    parser.add_argument(
        "--league-start", type=int, default=None, help="league.start_env_steps (default: its)"
    )
    parser.add_argument("--run", type=Path, default=Path("runs/bench-league-hour"))
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)

    league = {"scripted_ratio": args.scripted_ratio}
    if args.no_league:
        league = {"enabled": False}
    elif args.league_start is not None:
        league["start_env_steps"] = args.league_start
    settings = json.dumps({"league": league})  # JSON is YAML
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
        f.write(settings + "\n")
    cmd = [
        sys.executable, "-m", "learner", "train",
        "--steps", str(args.steps),
        "--time-limit", str(args.minutes * 60),
        "--eval-episodes", str(args.episodes),
        "--seed", str(args.seed),
        "--config", f.name,
        "--out", str(args.run),
        "--no-progress",
    ]  # fmt: skip
    start = time.monotonic()
    subprocess.run(cmd, check=True)
    total = time.monotonic() - start
    summary = json.loads((args.run / "summary.json").read_text())
    rows = [json.loads(line) for line in (args.run / "metrics.jsonl").read_text().splitlines()]
    result = {
        "command": " ".join(cmd[1:]).replace(f.name, "league.yaml"),
        "config": f"league.yaml: {settings}",
        "league": league,
        "env_version": envs.make("usv").metadata.get("version"),
        "scripted_ratio": args.scripted_ratio,
        "wall_seconds_total": total,
        "train_seconds": summary["wall_seconds"],
        "env_steps": summary["env_steps"],
        "updates": summary["updates"],
        "agents": {},
        "curve": eval_curve(rows),
    }
    print(f"{'agent':<10}{'learned':>9}  {'95 % CI':<16}{'scripted':>9}  bar   first crossed")
    for agent, learned in summary["trained"].items():
        scripted = summary["scripted"][agent]
        crossed = first_crossing(rows, agent, scripted["success_rate"])
        lo, hi = learned["ci95"]
        met = lo > scripted["success_rate"]
        result["agents"][agent] = {
            "learned": learned,
            "scripted": scripted,
            "bar_met": met,
            "first_crossed": crossed,
        }
        when = (
            f"{crossed['env_steps']:,} steps, {crossed['seconds'] / 60:.1f} min"
            if crossed
            else "never"
        )
        print(
            f"{agent:<10}{100 * learned['success_rate']:8.1f}%  [{100 * lo:4.1f}, {100 * hi:4.1f}]"
            f"   {100 * scripted['success_rate']:7.1f}%  {'yes' if met else 'no ':<4}  {when}"
        )
    print(f"{summary['env_steps']:,} env steps, {summary['wall_seconds'] / 60:.1f} min training")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
