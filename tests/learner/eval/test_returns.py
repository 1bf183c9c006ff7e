"""The mean episode return of an evaluation with its spread (for an env that reports no
success, the measure of the end-of-run table), and how a run tells that no episode of it
ever succeeded. Expected numbers are computed by hand in the comments."""

from __future__ import annotations

import math

import pytest

from learner.eval.curves import success_seen
from learner.eval.evaluate import any_success, reports_success
from learner.eval.matchup import Tally, return_interval


def test_return_interval_of_four_returns():
    # returns 1, 2, 3, 4: mean 2.5; squares 30; var (30 - 4 * 6.25) / 3 = 5/3
    got = return_interval(10.0, 30.0, 4)
    assert got["mean"] == 2.5
    assert got["std"] == pytest.approx(math.sqrt(5 / 3))  # 1.2910
    half = 1.96 * math.sqrt(5 / 3) / 2  # 1.2652
    assert got["ci95"] == pytest.approx([2.5 - half, 2.5 + half])
    assert return_interval(7.0, 49.0, 1) == {"mean": 7.0, "std": 0.0, "ci95": [7.0, 7.0]}
    assert return_interval(0.0, 0.0, 0)["ci95"] == [0.0, 0.0]


def test_a_tally_summed_from_parts_has_the_spread_of_the_whole():
    whole, first, second = Tally(), Tally(), Tally()
    for i, ret in enumerate([1000.0, 990.0, 1010.0, 1000.0]):
        whole.episodes += 1
        whole.add_return(ret)
        part = first if i < 2 else second
        part.episodes += 1
        part.add_return(ret)
    first.add(second)
    # mean 1000, deviations 0, -10, 10, 0: var 200 / 3
    for t in (whole, first):
        s = t.summary()
        assert s["return_mean"] == 1000.0
        assert s["return_std"] == pytest.approx(math.sqrt(200 / 3))  # 8.165
        half = 1.96 * math.sqrt(200 / 3) / 2  # 8.002
        assert s["return_ci95"] == pytest.approx([1000.0 - half, 1000.0 + half])


def test_any_success_counts_the_successes_of_every_evaluation():
    none = {"agent": {"successes": 0, "episodes": 100}}
    one = {"attacker": {"successes": 0}, "defender": {"successes": 1}}
    assert not any_success(none, None, {})
    assert any_success(none, one)


def test_success_seen_in_the_training_rows():
    rows = [
        {"charts/env_steps": 1, "agent/charts/success_rate": 0.0},
        {"charts/env_steps": 2, "agent/charts/success_rate": None},
        {"charts/env_steps": 3, "agent/charts/success_rate_vs_scripted": 0.5},
    ]
    assert not success_seen(rows)
    assert success_seen([*rows, {"agent/charts/success_rate": 0.01}])


def test_an_env_of_ours_reports_success_a_gymnasium_one_by_its_episodes():
    nothing = {"agent": {"successes": 0, "episodes": 8}}
    rows = [{"charts/env_steps": 1024, "agent/charts/success_rate": 0.0}]
    assert not reports_success("gym:InvertedPendulum-v5", ["agent"], rows, nothing, None)
    one = {"agent": {"successes": 1, "episodes": 8}}
    assert reports_success("gym:InvertedPendulum-v5", ["agent"], rows, nothing, one)
    won = [{"charts/env_steps": 2048, "agent/charts/success_rate": 0.25}]
    assert reports_success("gym:InvertedPendulum-v5", ["agent"], won, nothing)
    # the USV duel reports success even in a run in which nobody won yet
    usv = {"attacker": {"successes": 0}, "defender": {"successes": 0}}
    assert reports_success("usv", ["attacker", "defender"], [], usv, usv)
