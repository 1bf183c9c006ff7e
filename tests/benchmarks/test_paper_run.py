"""``benchmarks/paper/run.py``'s planning: runs shared between experiments (``runs_from``),
a run folder trained with other settings refused, ``--methods`` for training only; the eval
stage plays only the matches it has not played."""

from __future__ import annotations

import importlib
import importlib.util
import json
import os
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


def test_the_eval_stage_plays_only_the_matches_it_has_not(tmp_path, monkeypatch):
    from learner.eval.matchup import Tally

    monkeypatch.syspath_prepend(str(ROOT / "benchmarks" / "paper"))
    report = importlib.import_module("report")

    exp = run.load_experiment("soccer_scenes")
    runs = run.plan(exp, 1.0, tmp_path / "runs")[:2]
    for r in runs:
        (r.path / "checkpoints").mkdir(parents=True)
        (r.path / "checkpoints" / "latest.pt").write_bytes(r.label.encode())
    played = []

    def fake_play(matches, workers=None):
        played.append(len(matches))
        out = []
        for i, _ in enumerate(matches):
            t = Tally()
            t.episodes, t.successes = 10, i + 1
            out.append({a: t for a in ("blue_striker", "red_goalie")})
        return out

    monkeypatch.setattr(report, "play_matches", fake_play)
    monkeypatch.setattr(report, "load_side", lambda path: report.SCRIPTED)
    exp = {**exp, "crossplay": False}
    out = tmp_path / "out"
    out.mkdir()
    report.evaluate_runs(exp, runs, out, 10, None)
    first = (out / "eval.json").read_text()
    report.evaluate_runs(exp, runs, out, 10, None)  # nothing new: nothing played
    assert played == [5]  # 2 runs x 2 seats, and the scripted pair
    assert (out / "eval.json").read_text() == first
    (runs[1].path / "checkpoints" / "latest.pt").write_bytes(b"retrained")
    report.evaluate_runs(exp, runs, out, 10, None)  # one run retrained: its two matches
    report.evaluate_runs(exp, runs, out, 20, None)  # other episodes: all five again
    assert played == [5, 2, 5]
    # the cross-play: done when its file is newer than the runs and has their methods
    cp = out / "crossplay.json"
    first = {"mpo": runs[0]}
    assert not report.crossplay_done(cp, first, 10)
    cp.write_text(json.dumps({"episodes": 10, "methods": ["mpo", "scripted"]}))
    later = cp.stat().st_mtime + 5
    assert report.crossplay_done(cp, first, 10) and not report.crossplay_done(cp, first, 20)
    os.utime(runs[0].path / "checkpoints" / "latest.pt", (later, later))  # retrained since
    assert not report.crossplay_done(cp, first, 10)


def test_the_eval_stage_leaves_out_the_runs_not_trained_yet(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks" / "paper"))
    report = importlib.import_module("report")
    exp = run.load_experiment("usv_default_budget")
    runs = run.plan(exp, 1.0, tmp_path)
    for r in runs[:3]:  # seed 0 of the first three methods
        r.path.mkdir(parents=True)
        (r.path / "summary.json").write_text("{}")
    given = []
    monkeypatch.setattr(report, "evaluate_runs", lambda e, rs, *a: given.append(rs))
    run.stage_eval(exp, runs, tmp_path, 10)
    assert [r.label for r in given[0]] == [r.label for r in runs[:3]]
    assert f"left out, not trained yet: {runs[3].label}" in capsys.readouterr().out
    for r in runs[:3]:
        (r.path / "summary.json").unlink()
    with pytest.raises(SystemExit, match="no run is trained yet"):
        run.stage_eval(exp, runs, tmp_path, 10)


def test_a_run_whose_folder_is_not_here_keeps_its_stored_evaluation(tmp_path, monkeypatch, capsys):
    """An experiment extended on another machine: the runs trained there are in
    eval_matches.json only. The eval stage plays the runs here, takes the others as they
    were played, and leaves out a run with two stored matches (retrained: which is it?)."""
    from learner.eval.matchup import Tally

    monkeypatch.syspath_prepend(str(ROOT / "benchmarks" / "paper"))
    report = importlib.import_module("report")
    exp = {**run.load_experiment("usv_default_budget"), "crossplay": False}
    runs = run.plan(exp, 1.0, tmp_path / "runs")[:4]
    here, elsewhere, twice, never = runs
    (here.path / "checkpoints").mkdir(parents=True)
    (here.path / "checkpoints" / "latest.pt").write_bytes(b"weights")
    (here.path / "summary.json").write_text(json.dumps({"env_steps": 3_000_123}))
    out = tmp_path / "out"
    out.mkdir()
    # what the last eval.json said of the run trained elsewhere: the env steps it trained
    (out / "eval.json").write_text(json.dumps({"runs": {elsewhere.label: {"env_steps": 540_141}}}))

    def tally(k: int) -> dict:
        t = Tally()
        t.episodes, t.successes = 10, k
        return t.summary()

    cache = {
        f"{elsewhere.label}|{s}|10|abc": {"attacker": tally(7), "defender": tally(3)}
        for s in ("attacker", "defender")
    }
    for fp in ("old", "new"):
        for s in ("attacker", "defender"):
            cache[f"{twice.label}|{s}|10|{fp}"] = {"attacker": tally(1), "defender": tally(1)}
    (out / "eval_matches.json").write_text(json.dumps(cache))
    played = []

    def fake_play(matches, workers=None):
        played.append(len(matches))
        out = []
        for _ in matches:
            t = Tally()
            t.episodes, t.successes = 10, 5
            out.append({a: t for a in ("attacker", "defender")})
        return out

    monkeypatch.setattr(report, "play_matches", fake_play)
    monkeypatch.setattr(report, "load_side", lambda path: report.SCRIPTED)
    run.stage_eval(exp, runs, out, 10)
    printed = capsys.readouterr().out
    assert played == [3]  # the run here (2 seats) and the scripted pair, nothing stored
    assert f"as evaluated before (their folders are not here): {elsewhere.label}" in printed
    assert f"left out, not trained yet: {twice.label}, {never.label}" in printed
    table = json.loads((out / "eval.json").read_text())["runs"]
    assert list(table) == [here.label, elsewhere.label]
    assert table[elsewhere.label]["attacker"]["success_rate"] == 0.7
    assert table[elsewhere.label]["defender"]["success_rate"] == 0.3
    assert [table[r.label]["env_steps"] for r in (here, elsewhere)] == [3_000_123, 540_141]
    assert f"| {elsewhere.label} | 540,141 | 70.0 %" in (out / "eval.md").read_text()


def test_a_distributed_experiment_runs_mpo_train_without_serial_and_its_default_scenes(
    tmp_path, monkeypatch
):
    exp = run.load_experiment("usv_default_budget")
    runs = run.plan(exp, 1.0, tmp_path)
    assert len(runs) == len(exp["methods"]) * len(exp["seeds"])
    assert all(r.distributed and "scenes" not in r.config for r in runs)
    # the experiment's budget, and a method's own where it names one
    assert {r.config["steps"] for r in runs if r.method != "no-league-6m"} == {3_000_000}
    assert {r.config["steps"] for r in runs if r.method == "no-league-6m"} == {6_000_000}
    calls = []
    monkeypatch.setattr(run.subprocess, "call", lambda cmd, **kw: calls.append(cmd) or 0)
    run.train_one(runs[0])
    assert "train" in calls[0] and "--serial" not in calls[0]
    serial = run.plan(run.load_experiment("usv_methods"), 1.0, tmp_path)[0]
    run.train_one(serial)
    assert "--serial" in calls[1]


def test_a_wallclock_budget_is_the_time_of_its_methods_run_of_the_same_seed(tmp_path, monkeypatch):
    exp = {
        "name": "x",
        "env": "usv",
        "methods": {
            "mpo": {"algo": "mpo"},
            "maddpg": {"algo": "maddpg", "steps": 50_000_000, "wallclock_of": "mpo"},
        },
        "scenes": [2],
        "seeds": [0, 1],
        "steps": 1000,
    }
    runs = run.plan(exp, 1.0, tmp_path)
    maddpg = [r for r in runs if r.method == "maddpg"]
    assert [r.config["steps"] for r in maddpg] == [50_000_000, 50_000_000]
    with pytest.raises(SystemExit, match="waits for its wallclock_of run"):
        run.stage_train(maddpg, 1, runs)  # the MPO runs are not trained yet
    trained = []

    def fake_train(r):
        r.path.mkdir(parents=True, exist_ok=True)
        wall = 100.0 + r.seed if r.method == "mpo" else 1.0
        # summary.json as mpo train writes it: the counters at its top level
        (r.path / "summary.json").write_text(json.dumps({"env_steps": 1000, "wall_seconds": wall}))
        trained.append((r.label, r.config.get("time_limit")))
        return r, 0, wall

    monkeypatch.setattr(run, "train_one", fake_train)
    run.stage_train(runs, 1, runs)
    # the step-budget runs first, then each timed run with its seed's MPO wall-clock
    assert trained == [
        ("mpo-m2-s0", None),
        ("mpo-m2-s1", None),
        ("maddpg-m2-s0", 100.0),
        ("maddpg-m2-s1", 101.0),
    ]
    with pytest.raises(SystemExit, match="no method"):
        run.plan({**exp, "methods": {"m": {"algo": "mpo", "wallclock_of": "nope"}}}, 1.0, tmp_path)


def test_the_differences_table_gives_the_first_method_minus_each_other(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks" / "paper"))
    report = importlib.import_module("report")

    class R:
        def __init__(self, label):
            self.label = label

    def res(k):
        return {"successes": k, "episodes": 100, "success_rate": k / 100}

    groups = {"a": [R("a0"), R("a1")], "b": [R("b0"), R("b1")]}
    summary = {
        "runs": {
            "a0": {"x": res(60), "y": res(30)},
            "a1": {"x": res(70), "y": res(30)},
            "b0": {"x": res(40), "y": res(30)},
            "b1": {"x": res(50), "y": res(30)},
        }
    }
    d = report.differences(summary, groups, ("x", "y"))["b"]
    assert d["from"] == "a"
    assert d["x"]["pooled"] == pytest.approx(0.2)
    lo, hi = d["x"]["pooled_ci95"]
    half = 1.96 * (0.65 * 0.35 / 200 + 0.45 * 0.55 / 200) ** 0.5
    assert (lo, hi) == pytest.approx((0.2 - half, 0.2 + half))
    assert d["x"]["seed_mean"] == pytest.approx(0.2)
    blo, bhi = d["x"]["seed_bootstrap_ci95"]
    assert 0.05 <= blo <= 0.2 <= bhi <= 0.35
    assert d["y"]["pooled"] == 0 and d["y"]["seed_bootstrap_ci95"] == [0.0, 0.0]


def test_the_eval_table_gives_the_env_steps_a_run_trained(tmp_path, monkeypatch):
    """A run with a wall-clock budget stops short of its planned steps: the eval table's
    env steps are what its summary.json says it trained, the plan only before it has one."""
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks" / "paper"))
    report = importlib.import_module("report")

    class R:
        def __init__(self, path):
            self.path, self.config = path, {"steps": 50_000_000}

    done, planned = R(tmp_path / "done"), R(tmp_path / "planned")
    done.path.mkdir()
    (done.path / "summary.json").write_text(json.dumps({"env_steps": 522_526}))
    assert report.trained_env_steps(done) == 522_526
    assert report.trained_env_steps(planned) == 50_000_000
    # a folder that is not here: what the last eval.json said, if it said it
    assert report.trained_env_steps(planned, {"env_steps": 540_141}) == 540_141
    assert report.trained_env_steps(planned, {}) == 50_000_000
