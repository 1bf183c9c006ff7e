"""benchmarks/seeds_table.py: per-seed and pooled rates of several runs' summaries, with
Wilson intervals and the pooled difference learned minus scripted."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.scripts import load_script

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "seeds_table.py"
seeds_table = load_script(SCRIPT, "seeds_table")


def _run(dirpath: Path, learned: int, scripted: int, n: int = 1000) -> Path:
    dirpath.mkdir(parents=True)
    result = lambda k: {"successes": k, "episodes": n}  # noqa: E731
    summary = {"trained": {"attacker": result(learned)}, "scripted": {"attacker": result(scripted)}}
    (dirpath / "summary.json").write_text(json.dumps(summary))
    return dirpath


def test_pooled_counts_intervals_and_the_difference(tmp_path):
    _run(tmp_path / "r-s0", 530, 596)
    _run(tmp_path / "r-s1", 470, 555)
    result = seeds_table.table(seeds_table.runs_of([str(tmp_path / "r-s*")]))
    pooled = result["agents"]["attacker"]["pooled"]
    assert pooled["learned"]["successes"] == 1000 and pooled["learned"]["episodes"] == 2000
    assert pooled["scripted"]["rate"] == pytest.approx(1151 / 2000)
    lo, hi = pooled["learned"]["ci95"]  # Wilson at 0.5, n = 2000: 0.5 -/+ 0.02190
    assert (lo, hi) == pytest.approx((0.47811, 0.52189), abs=1e-5)
    p1, p2 = 0.5, 0.5755
    half = 1.96 * math.sqrt(p1 * (1 - p1) / 2000 + p2 * (1 - p2) / 2000)
    assert pooled["difference_ci95"] == pytest.approx((p1 - p2 - half, p1 - p2 + half))
    assert [row["learned"]["successes"] for row in result["agents"]["attacker"]["seeds"]] == [
        530,
        470,
    ]


def test_a_run_without_a_summary_is_named(tmp_path):
    (tmp_path / "empty").mkdir()
    out = subprocess.run(
        [sys.executable, str(SCRIPT), str(tmp_path / "empty")], capture_output=True, text=True
    )
    assert out.returncode != 0 and "no summary.json in" in out.stderr
