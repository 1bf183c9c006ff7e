"""learner.eval.curves: the evaluation curve of a run and when a bar was first crossed."""

from __future__ import annotations

from learner.eval.curves import eval_curve, first_crossing


def test_first_crossing_is_the_first_row_at_or_above_the_bar():
    rows = [
        {"time": 10.0, "charts/env_steps": 100, "eval/blue_striker/success_rate": 0.1},
        {"time": 20.0, "charts/env_steps": 200},
        {"time": 30.0, "charts/env_steps": 300, "eval/blue_striker/success_rate": 0.2},
        {"time": 40.0, "charts/env_steps": 400, "eval/blue_striker/success_rate": 0.3},
    ]
    assert first_crossing(rows, "blue_striker", 0.2) == {
        "env_steps": 300,
        "seconds": 30.0,
        "rate": 0.2,
    }
    assert first_crossing(rows, "blue_striker", 0.5) is None
    assert first_crossing(rows, "blue_goalie", 0.0) is None
    assert first_crossing(rows, "blue_striker", 0.2, strict=True)["env_steps"] == 400


def test_eval_curve_keeps_the_evaluation_rows_only():
    rows = [
        {"time": 1.0, "updates": 1, "charts/env_steps": 10, "charts/SPS": 5.0},
        {"time": 2.0, "updates": 2, "charts/env_steps": 20, "eval/a/success_rate": 0.5,
         "a/charts/episodic_return": 3.0},
    ]  # fmt: skip
    assert eval_curve(rows) == [
        {"time": 2.0, "updates": 2, "env_steps": 20, "eval/a/success_rate": 0.5}
    ]
