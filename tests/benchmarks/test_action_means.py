"""``benchmarks/action_means.py``: the fractions of steps whose Gaussian mean lies beyond
the action bounds, on a policy whose means are put there by hand."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from learner.algo.factory import make_algorithm
from learner.contract.config import TrainConfig
from learner.contract.problem import build_problem
from learner.eval.matchup import Side
from tests.support.scripts import load_script

ROOT = Path(__file__).resolve().parents[2]


def _side(throttle: float, rudder: float) -> Side:
    """Untrained USV policies, the defender's output biases set to (throttle, rudder): with
    the output layer's small init its means sit within about 0.1 of them."""
    cfg = TrainConfig.from_dict({"env": "usv", "eval_episodes": 0})
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    with torch.no_grad():
        algo.actors["defender"].net[-1].bias.copy_(torch.tensor([throttle, rudder]))
    return Side("hand-made", env="usv", mapping=problem.mapping, weights=algo.actor_weights(),
                version=0, algo="mpo")  # fmt: skip


def test_means_beyond_the_bounds_are_counted():
    means = load_script(ROOT / "benchmarks" / "action_means.py", "action_means")
    row = means.mean_stats(_side(0.5, 2.5), "defender", episodes=2)
    throttle, rudder = row["dims"]
    assert row["steps"] > 50 and row["episodes"] == 2
    assert throttle["beyond_bounds"] == 0.0 and throttle["beyond_twice"] == 0.0
    assert rudder["beyond_bounds"] == 1.0 and rudder["beyond_twice"] == 1.0
    assert throttle["quantiles"]["0.5"] == pytest.approx(0.5, abs=0.15)
    assert rudder["quantiles"]["0.5"] == pytest.approx(2.5, abs=0.15)
    # within the bounds on the other side: nothing beyond
    inside = means.mean_stats(_side(-0.5, -0.8), "defender", episodes=1)["dims"]
    assert [d["beyond_bounds"] for d in inside] == [0.0, 0.0]


def test_a_run_that_does_not_exist_is_a_clear_error(tmp_path, capsys):
    means = load_script(ROOT / "benchmarks" / "action_means.py", "action_means")
    assert means.main([str(tmp_path / "nope")]) == 2
    assert "no such run directory" in capsys.readouterr().err
