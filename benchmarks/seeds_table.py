"""The final evaluations of several runs of one job (its seeds) as one table: per seed and
pooled, each learned agent against the scripted others and the scripted player in its seat
on the same start states, with Wilson 95 % intervals, and the pooled difference learned minus
scripted with its 95 % interval (two proportions, normal approximation).

    python benchmarks/seeds_table.py runs/default-s0 runs/default-s1 runs/default-s2
    python benchmarks/seeds_table.py 'runs/default-s*' --out seeds.json

Reads each run's ``summary.json`` (``trained`` and ``scripted``, written at the end of
``mpo train``); prints a Markdown table and, with ``--out``, writes the numbers as JSON.
Nothing is trained or played here.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import sys
from pathlib import Path

from learner.eval.matchup import wilson


def runs_of(patterns: list[str]) -> list[Path]:
    """The run directories the patterns name (globs expanded), each with a summary.json."""
    found = []
    for pattern in patterns:
        matches = sorted(glob.glob(pattern)) or [pattern]
        found += [Path(m) for m in matches]
    missing = [str(r) for r in found if not (r / "summary.json").is_file()]
    if missing:
        raise SystemExit(f"seeds_table: no summary.json in {', '.join(missing)}")
    return found


def difference_ci(k1: int, n1: int, k2: int, n2: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % interval of p1 - p2 for two independent proportions (Wald)."""
    p1, p2 = k1 / n1, k2 / n2
    half = z * math.sqrt(p1 * (1 - p1) / n1 + p2 * (1 - p2) / n2)
    return p1 - p2 - half, p1 - p2 + half


def table(runs: list[Path]) -> dict:
    """Per agent: each seed's learned and scripted counts, and the pooled figures."""
    summaries = {run: json.loads((run / "summary.json").read_text()) for run in runs}
    agents = sorted({a for s in summaries.values() for a in s.get("trained", {})})
    out = {"runs": [r.name for r in runs], "agents": {}}
    for agent in agents:
        rows, pool = [], {"learned": [0, 0], "scripted": [0, 0]}
        for run, summary in summaries.items():
            row = {"run": run.name}
            for side, key in (("learned", "trained"), ("scripted", "scripted")):
                result = summary.get(key, {}).get(agent)
                if result is None:
                    continue
                k, n = result["successes"], result["episodes"]
                row[side] = {"successes": k, "episodes": n, "rate": k / n, "ci95": wilson(k, n)}
                pool[side][0] += k
                pool[side][1] += n
            rows.append(row)
        pooled = {
            side: {"successes": k, "episodes": n, "rate": k / n, "ci95": wilson(k, n)}
            for side, (k, n) in pool.items()
            if n
        }
        if len(pooled) == 2:
            pooled["difference_ci95"] = difference_ci(*pool["learned"], *pool["scripted"])
        out["agents"][agent] = {"seeds": rows, "pooled": pooled}
    return out


def _pct(result: dict | None) -> str:
    if not result:
        return "-"
    lo, hi = result["ci95"]
    return f"{100 * result['rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def markdown(result: dict) -> str:
    lines = []
    for agent, data in result["agents"].items():
        lines += [f"{agent}:", "", "| run | learned | scripted, same starts |", "|---|---|---|"]
        for row in data["seeds"]:
            lines.append(
                f"| {row['run']} | {_pct(row.get('learned'))} | {_pct(row.get('scripted'))} |"
            )
        pooled = data["pooled"]
        lines.append(f"| pooled | {_pct(pooled.get('learned'))} | {_pct(pooled.get('scripted'))} |")
        if "difference_ci95" in pooled:
            lo, hi = pooled["difference_ci95"]
            lines.append(f"| learned - scripted | [{100 * lo:+.1f}, {100 * hi:+.1f}] points | |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", help="run directories or globs")
    parser.add_argument("--out", type=Path, help="write the numbers as JSON here")
    args = parser.parse_args(argv)
    result = table(runs_of(args.runs))
    print(markdown(result))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
        print(f"written: {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
