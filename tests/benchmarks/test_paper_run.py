"""``benchmarks/paper/run.py``'s planning: runs shared between experiments (``runs_from``),
a run folder trained with other settings refused, ``--methods`` for training only."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
SPEC = importlib.util.spec_from_file_location("paper_run", ROOT / "benchmarks/paper/run.py")
run = importlib.util.module_from_spec(SPEC)
sys.modules["paper_run"] = run
SPEC.loader.exec_module(run)


def test_the_ablation_shares_the_methods_runs_and_trains_its_own(tmp_path):
    runs = run.plan(run.load_experiment("usv_ablation"), 1.0, tmp_path)
    by_label = {r.label: r for r in runs}
    assert len(runs) == 6 * 3
    assert by_label["mpo-m2-s1"].path == tmp_path / "usv_methods" / "mpo-m2-s1"
    assert by_label["ppo-m2-s2"].path == tmp_path / "usv_methods" / "ppo-m2-s2"
    assert by_label["no-league-m2-s0"].path == tmp_path / "usv_ablation" / "no-league-m2-s0"
    assert by_label["no-league-m2-s0"].config["league"] == {"enabled": False}
    assert by_label["local-critic-m2-s0"].config["ppo"] == {"critic": "local"}
    # the shared runs are planned exactly as usv_methods plans them
    methods = {r.label: r for r in run.plan(run.load_experiment("usv_methods"), 1.0, tmp_path)}
    for label in ("mpo-m2-s0", "ppo-m2-s2"):
        assert by_label[label].config == methods[label].config
        assert by_label[label].path == methods[label].path
    assert all("runs_from" not in r.config for r in runs)


def test_a_folder_trained_with_other_settings_stops_the_train_stage(tmp_path):
    runs = run.plan(run.load_experiment("usv_methods"), 1.0, tmp_path)
    first = runs[0]
    first.path.parent.mkdir(parents=True)
    cfg = first.path.parent / f"{first.label}.yaml"
    cfg.write_text(yaml.safe_dump(first.config))
    run.check_settings(runs)  # the same settings: fine
    cfg.write_text(yaml.safe_dump({**first.config, "steps": 5}))
    with pytest.raises(SystemExit, match="other settings"):
        run.check_settings(runs)


def test_methods_is_for_training_and_names_known_methods(capsys):
    with pytest.raises(SystemExit):
        run.main(["usv_ablation", "--methods", "no-league"])
    assert "--methods goes with --stage train" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        run.main(["usv_ablation", "--stage", "train", "--methods", "nope"])
    assert "['nope'] not in usv_ablation" in capsys.readouterr().err
