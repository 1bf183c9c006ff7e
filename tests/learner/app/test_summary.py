"""``summary.json`` holds the run's final episode accounting, in both modes: how every
episode sent ended (trained, stale, rejected, duplicate, overflow, buffered) and those that
never arrived (lost, abandoned), with the reasons of the refusals."""

import json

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
