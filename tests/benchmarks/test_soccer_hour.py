"""benchmarks/soccer_hour.py's evaluation on a tiny soccer run (no hour of training)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from learner.app.serial import SerialTrainer
from learner.contract.config import TrainConfig
from tests.support.scripts import load_script

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "soccer_hour.py"


def _module():
    return load_script(SCRIPT, "soccer_hour")


@pytest.mark.slow
def test_skip_train_evaluates_a_run(tmp_path):
    run = tmp_path / "run"
    cfg = TrainConfig.from_dict(
        {
            "env": "soccer",
            "env_config": {"max_steps": 100},
            "scenes": 1,
            "steps": 1000,
            "steps_per_round": 500,
            "eval_episodes": 0,
            "eval_every": 1,
            "eval_every_episodes": 5,
        }
    )
    SerialTrainer(cfg, run, progress=False).train()
    out = tmp_path / "result.json"
    mod = _module()
    args = ["--skip-train", "--run", str(run), "--episodes", "30", "--workers", "1"]
    figure = tmp_path / "curve.png"
    assert mod.main([*args, "--out", str(out), "--figure", str(figure)]) == 0
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    figure.unlink()
    assert mod.main(["--redraw", "--out", str(out), "--figure", str(figure)]) == 0
    assert figure.stat().st_size > 10_000  # three panels of curves
    result = json.loads(out.read_text())
    matches = result["matches"]
    assert set(matches) == {"scripted", "learned_striker", "learned_goalie", "learned_team"}
    for match in matches.values():
        g = match["goal_difference"]
        assert g["episodes"] == 30
        assert g["scored"] + g["conceded"] <= 30
        assert g["ci95"][0] <= g["mean"] <= g["ci95"][1]
        assert g["mean"] == pytest.approx((g["scored"] - g["conceded"]) / 30)
        # the striker succeeds when blue scores, the goalie when blue does not concede
        assert match["players"]["blue_striker"]["successes"] == g["scored"]
        assert match["players"]["blue_goalie"]["successes"] == 30 - g["conceded"]
    bars = result["bars"]
    assert bars["blue_team"]["met"] == (bars["blue_team"]["ci95"][0] > 0)
    for agent in ("blue_striker", "blue_goalie"):
        assert bars[agent]["met"] == (bars[agent]["ci95"][0] > bars[agent]["scripted"])
    # the scripted baseline is one match: the same rates wherever a bar reads it
    assert (
        bars["blue_striker"]["scripted"]
        == (matches["scripted"]["players"]["blue_striker"]["success_rate"])
    )
    assert result["env_steps"] >= 1000
    rows = result["curve"]
    assert rows and all("eval/team_blue/goal_difference" in r for r in rows)
    assert all("eval/team_red/goal_difference" in r for r in rows)
