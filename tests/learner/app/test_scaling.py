"""Live scaling: a worker scaled away either finishes its last episode (pushed) or
abandons it (counted), and the counts say which; ``--autoscale`` follows the CPUs
the cluster has free."""

import json
import time

import pytest
import ray

from learner.app.cli.main import main
from learner.app.distributed import launch
from learner.app.job import Job
from learner.service.server import status_message
from tests.support.helpers import counts_add_up, toy_cfg, toy_core, toy_episodes

# episodes of exactly 300 steps of 10 ms: 3 s in which a worker can be cut off
SLOW = "tests.support.helpers:SlowWalkEnv"
SLOW_CONFIG = {"step_seconds": 0.01, "max_steps": 300, "goal": 1_000}


def _stats(started: int, played: int, pushed: int, done: bool) -> dict:
    return {"episodes": played, "pushed": pushed, "episode_index": started, "done": done}


def test_core_counts_finished_and_abandoned_workers(tmp_path):
    core = toy_core(tmp_path)
    for scene_id, n in ((0, 3), (1, 2)):
        for i, ep in enumerate(toy_episodes(core, n, scene_id=scene_id)):
            assert core.ingest(ep, f"inc-{scene_id}", i) == "accepted"
    # scene-0 started 3 episodes and the learner has all 3: finished
    done = core.remove_worker("scene-0", _stats(started=3, played=3, pushed=3, done=True))
    assert done == {
        "worker_id": "scene-0",
        "last_episode": "finished",
        "episodes": 3,
        "pushed": 3,
        "abandoned": 0,
    }
    # scene-1 had started its third episode when it was cut off: 3 - 2 received = 1
    cut = core.remove_worker("scene-1", _stats(started=3, played=2, pushed=2, done=False))
    assert cut["last_episode"] == "abandoned" and cut["abandoned"] == 1
    # scene-2 never answered its stop: one episode (the one it was playing) counted
    silent = core.remove_worker("scene-2", None)
    assert silent["last_episode"] == "abandoned" and silent["abandoned"] == 1
    assert silent["episodes"] == -1 and silent["pushed"] == -1
    s = core.status()
    assert s["episodes_abandoned"] == 2
    assert [r["worker_id"] for r in s["removed"]] == ["scene-0", "scene-1", "scene-2"]
    assert s["episodes_received"] == 5 and counts_add_up(s)
    assert s["workers"]["scene-0"]["removed"] and s["workers"]["scene-1"]["removed"]
    # a new worker of a removed name is a fresh start, not a restart (nothing lost)
    ep = toy_episodes(core, 1, scene_id=0)[0]
    assert core.ingest(ep, "inc-new", 3) == "accepted"
    s = core.status()
    assert s["episodes_lost"] == 0 and not s["workers"]["scene-0"]["removed"]
    # what mpo status receives carries the records and the placement
    core.place("learner", {"node_id": "ab" * 28, "hostname": "h", "pid": 7})
    msg = status_message(core.status())
    assert msg.episodes_abandoned == 2 and [r.abandoned for r in msg.removed] == [0, 1, 1]
    assert msg.placement["learner"].pid == 7


def test_the_placement_of_a_replaced_process_is_left_out(tmp_path):
    """A worker's placement names its incarnation: once the learner sees a newer one push
    (Ray restarted the worker), the old record is no longer shown; the new one is, whether
    the driver sends it before or after the new process's first episode."""
    core = toy_core(tmp_path)
    ep0, ep1, ep2 = toy_episodes(core, 3)
    where = {"node_id": "ab" * 28, "hostname": "h", "pid": 100, "incarnation": "inc-a"}
    core.place("scene-0", where)
    assert core.ingest(ep0, "inc-a", 0) == "accepted"
    assert core.status()["placement"]["scene-0"] == {
        "node_id": "ab" * 28,
        "hostname": "h",
        "pid": 100,
    }
    assert core.ingest(ep1, "inc-b", 1) == "accepted"  # a new process: pid 100 is gone
    s = core.status()
    assert s["workers"]["scene-0"]["restarts"] == 1 and "scene-0" not in s["placement"]
    core.place("scene-0", {**where, "pid": 200, "incarnation": "inc-b"})
    assert core.status()["placement"]["scene-0"]["pid"] == 200
    # the driver first: the third process placed before its first episode arrives
    core.place("scene-0", {**where, "pid": 300, "incarnation": "inc-c"})
    assert core.status()["placement"]["scene-0"]["pid"] == 300
    assert core.ingest(ep2, "inc-c", 2) == "accepted"
    s = core.status()
    assert s["placement"]["scene-0"]["pid"] == 300 and s["workers"]["scene-0"]["restarts"] == 2
    assert status_message(s).placement["scene-0"].pid == 300


def _wait(predicate, timeout: float, what: str, job: Job):
    deadline = time.monotonic() + timeout
    while True:
        s = job.status()
        if predicate(s):
            return s
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


def _received(s, worker_id: str) -> int:
    return s["workers"].get(worker_id, {}).get("episodes", 0)


@pytest.mark.ray
@pytest.mark.slow
def test_removed_workers_finish_or_abandon(ray_session, tmp_path, capsys):
    cfg = toy_cfg(env=SLOW, env_config=SLOW_CONFIG, scenes=3, steps=10_000_000, steps_per_round=600)
    run = tmp_path / "run"
    job = Job(cfg, run, resume=False)
    try:
        _wait(
            lambda s: all(_received(s, f"scene-{i}") >= 1 for i in range(3)),
            90,
            "the three workers did not push an episode each",
            job,
        )
        assert job.record_placement(timeout=30)  # what the driver's wait loop does
        # scale to 2: scene-2 finishes the episode it is playing and pushes it
        job.scale(2)
        finished = job.removed["scene-2"]
        # scene-1 is stopped just after an episode arrived, with no time to finish the next
        seen = _received(job.status(), "scene-1")
        _wait(lambda s: _received(s, "scene-1") > seen, 30, "scene-1 pushed nothing", job)
        cut = job.stop_worker(1, timeout=0.0)
        s = job.status()
        assert main(["status", "--run", str(run)]) == 0
        text = capsys.readouterr().out
        assert main(["status", "--run", str(run), "--json"]) == 0
        shown = json.loads(capsys.readouterr().out)
    finally:
        end = job.shutdown()
    print(f"scene-2 stopped after {finished['episodes']} episodes; scene-1 cut off")

    # scene-2: every episode it started reached the learner, its last one included
    assert finished["done"] and finished["error"] is None
    assert finished["episodes"] == finished["pushed"] == finished["episode_index"]
    assert s["workers"]["scene-2"]["next_episode_index"] == finished["episode_index"]
    assert _received(s, "scene-2") == finished["pushed"]
    # scene-1: it was playing one more episode than the learner has; that one is abandoned
    assert not cut["done"]
    assert cut["episode_index"] == s["workers"]["scene-1"]["next_episode_index"] + 1
    records = {r["worker_id"]: r for r in s["removed"]}
    assert records["scene-2"] == {
        "worker_id": "scene-2",
        "last_episode": "finished",
        "episodes": finished["episodes"],
        "pushed": finished["pushed"],
        "abandoned": 0,
    }
    assert records["scene-1"]["last_episode"] == "abandoned"
    assert records["scene-1"]["abandoned"] == 1
    assert s["episodes_abandoned"] == 1
    # mpo status shows both, and the counts
    assert "removed scene-2: last episode finished" in text
    assert "removed scene-1: last episode abandoned" in text and "abandoned 1" in text
    assert shown["episodes_abandoned"] == 1  # a number (protobuf's JSON would say "1")
    assert [r["last_episode"] for r in shown["removed"]] == ["finished", "abandoned"]
    flags = {w["worker_id"]: w["removed"] for w in shown["workers"]}
    assert flags == {"scene-0": False, "scene-1": True, "scene-2": True}
    assert {"learner", "scene-0", "scene-1", "scene-2"} <= set(shown["placement"])
    status = end["status"]
    assert status["episodes_abandoned"] == 1 and status["episodes_lost"] == 0
    assert sorted(end["workers"]) == ["scene-0"]
    assert counts_add_up(status)


@pytest.mark.ray
@pytest.mark.slow
def test_autoscale_grows_to_the_free_cpus(ray_session, tmp_path):
    # the actors of earlier tests give their CPUs back a moment after they end
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        free = ray.available_resources().get("CPU", 0)
        if free == ray.cluster_resources().get("CPU", 0):
            break
        time.sleep(0.2)
    free = int(free)
    assert free >= 2, f"the session's Ray has {free} CPUs free; the test needs 2"
    cfg = toy_cfg(
        scenes=1,
        steps=30_000,
        steps_per_round=300,
        runtime={
            "buffer_rounds": 20.0,
            "scene_cpus": 1.0,
            "autoscale_min": 1,
            "autoscale_max": 8,
            "autoscale_interval": 1.0,
        },
    )
    summary = launch(cfg, tmp_path / "run", progress=False)
    want = min(free, 8)
    assert sorted(summary["workers"]) == [f"scene-{i}" for i in range(want)]
    assert all(w["episodes"] > 0 for w in summary["workers"].values())
    assert summary["removed"] == []  # it grew once, to the free CPUs, and never overshot
    placed = sorted(k for k in summary["placement"] if k != "learner")
    assert placed == [f"scene-{i}" for i in range(want)]
    assert summary["counts"]["episodes_abandoned"] == 0
