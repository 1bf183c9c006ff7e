"""``summary.json`` holds the run's final episode accounting, in both modes: how every
episode sent ended (trained, stale, rejected, duplicate, overflow, buffered) and those that
never arrived (lost, abandoned), with the reasons of the refusals."""

import json

import pytest

from learner.app.summary import ACCOUNTING, episode_accounting, format_summary, write_summary
from learner.contract.problem import build_problem
from learner.service.rundir import RunDir
from tests.support.helpers import counts_add_up, toy_cfg, toy_core, toy_episodes


def test_the_learners_last_status_is_the_summarys_accounting(tmp_path):
    core = toy_core(tmp_path)
    episodes = toy_episodes(core, 3)
    assert core.ingest(episodes[0], "inc-a", 0) == "accepted"
    assert core.ingest(episodes[0], "inc-a", 0) == "duplicate"
    assert core.ingest(episodes[1], "inc-b", 1) == "accepted"  # a restart: one lost
    core.count_reject("unauthenticated")
    core.remove_worker("scene-0", None)  # killed mid-episode: one abandoned
    status = core.status()
    counts = episode_accounting(status)
    assert counts == {
        "episodes_received": 4,
        "episodes_trained": 0,
        "episodes_stale": 0,
        "episodes_rejected": 1,
        "episodes_duplicate": 1,
        "episodes_overflow": 0,
        "episodes_buffered": 2,
        "episodes_lost": 1,
        "episodes_abandoned": 1,
        "rejected_by_reason": {"unauthenticated": 1},
    }
    assert counts_add_up(counts)

    cfg = toy_cfg()
    run = RunDir(tmp_path / "summary", tensorboard=False)
    counters = {"env_steps": 0, "updates": 0, "episodes": 0, "wall_seconds": 1.0}
    weights = core.algo.actor_weights()
    write_summary(cfg, build_problem(cfg), run, weights, counters, None, None, counts)
    written = json.loads((run.path / "summary.json").read_text())
    assert written["counts"] == counts
    text = format_summary(written)
    assert "episodes: received 4  trained 0  stale 0  rejected 1  duplicate 1" in text
    assert "lost 1  abandoned 1" in text


def test_a_serial_run_accounts_for_every_episode_as_trained(tmp_path):
    cfg = toy_cfg()
    run = RunDir(tmp_path / "serial", tensorboard=False)
    problem = build_problem(cfg)
    counters = {"env_steps": 2_000, "updates": 10, "episodes": 57, "wall_seconds": 1.0}
    core = toy_core(tmp_path)
    write_summary(cfg, problem, run, core.algo.actor_weights(), counters, None)
    counts = json.loads((run.path / "summary.json").read_text())["counts"]
    assert set(counts) == {f"episodes_{k}" for k in ACCOUNTING} | {"rejected_by_reason"}
    assert counts["episodes_received"] == counts["episodes_trained"] == 57
    assert sum(counts[f"episodes_{k}"] for k in ACCOUNTING) == 2 * 57
    assert counts_add_up(counts)


SUCCESS_SUMMARY = {
    "env_steps": 3_000_000,
    "updates": 732,
    "wall_seconds": 3600.0,
    "eval_episodes": 200,
    "trained": {"attacker": {"success_rate": 0.4}, "defender": {"success_rate": 0.365}},
    "untrained": {"attacker": {"success_rate": 0.1}, "defender": {"success_rate": 0.0}},
    "scripted": {"attacker": {"success_rate": 0.55}, "defender": {"success_rate": 0.2}},
}


def test_an_env_with_success_keeps_the_success_table():
    for summary in (SUCCESS_SUMMARY, {**SUCCESS_SUMMARY, "measure": "success_rate"}):
        assert format_summary(summary).splitlines()[1:] == [
            "agent (vs scripted others)     untrained   trained  scripted",
            "attacker                           10.0%     40.0%     55.0%",
            "defender                            0.0%     36.5%     20.0%",
        ]


def test_an_env_without_success_gets_the_mean_returns_with_their_intervals():
    summary = {
        "env_steps": 60_000,
        "updates": 15,
        "wall_seconds": 50.0,
        "eval_episodes": 100,
        "measure": "return",
        "untrained": {"agent": {"return_mean": 9.5, "return_ci95": [9.0, 10.0]}},
        "trained": {"agent": {"return_mean": 1000.0, "return_ci95": [1000.0, 1000.0]}},
        "scripted": {},
    }
    assert format_summary(summary).splitlines()[1:] == [
        "mean episode return ± its 95 % interval (the env reports no success)",
        "agent                                      untrained               trained",
        "agent                                    9.50 ± 0.50        1000.00 ± 0.00",
    ]


@pytest.mark.slow
def test_a_gymnasium_run_reports_returns_not_a_success_rate_of_0(tmp_path, capsys):
    """gym:InvertedPendulum-v5 reports no success: the closing table and summary.json give
    the mean episode return, untrained vs trained, each with its 95 % interval."""
    from learner.app.cli.main import main

    (tmp_path / "cfg.yaml").write_text("eval_episodes: 8\nsteps_per_round: 1024\nscenes: 1\n")
    argv = ["train", "--serial", "--env", "gym:InvertedPendulum-v5", "--steps", "2000"]
    argv += ["--config", str(tmp_path / "cfg.yaml"), "--no-progress", "--out", str(tmp_path / "r")]
    assert main(argv) == 0
    out = capsys.readouterr().out.splitlines()
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["measure"] == "return"
    table = out[out.index(next(x for x in out if x.startswith("mean episode return"))) :]
    assert not any("%" in line for line in table[1:])
    assert table[1].split() == ["agent", "untrained", "trained"]
    cells = table[2].split()
    assert cells[0] == "agent" and cells[2] == cells[5] == "±"
    for key, mean, half in (("untrained", cells[1], cells[3]), ("trained", cells[4], cells[6])):
        r = summary[key]["agent"]
        assert "success_rate" not in r and "ci95" not in r and "successes" not in r
        assert r["episodes"] == 8
        low, high = r["return_ci95"]
        assert low <= r["return_mean"] <= high
        assert (mean, half) == (f"{r['return_mean']:.2f}", f"{(high - low) / 2:.2f}")
        assert r["return_mean"] >= 1.0  # +1 a step the pole stays up: at least one step


def test_a_worker_that_does_not_answer_at_the_end_keeps_the_learners_record(tmp_path):
    """A worker killed just before the end is restarting when the driver asks it to stop:
    its summary entry says so and carries what the learner received from it."""
    from learner.app.job import unanswered_worker

    core = toy_core(tmp_path)
    episodes = toy_episodes(core, 2)
    assert core.ingest(episodes[0], "inc-a", 0) == "accepted"
    assert core.ingest(episodes[1], "inc-b", 1) == "accepted"  # a new process: one restart
    learned = core.status()["workers"][episodes[0].worker_id]
    error = "The actor 4f2a... is restarting; the task will be retried"  # Ray's words, cut
    entry = unanswered_worker(error, learned)
    assert entry["state"] == "restarting"
    assert entry["learner"]["episodes"] == 2 and entry["learner"]["restarts"] == 1
    assert entry["learner"]["steps"] == sum(e.num_steps for e in episodes) > 0
    gone = unanswered_worker("GetTimeoutError: Get timed out", None)
    assert gone == {"state": "unreachable", "learner": {}}
