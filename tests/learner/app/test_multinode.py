"""A real Ray cluster of three nodes on one machine, started with ``ray start``: a head with
the custom resource ``scenes``, a second node with ``learner`` and ``scenes``, and a third.
``ray job submit -- mpo train --address auto`` must put the learner on the node with
``learner`` (not the head, where the job's driver runs: without the resource Ray puts
such an actor on either node) and spread the scene workers over the nodes.

A third node with ``scenes`` only loses its power mid-run (its scene workers are placed
again on the others, ``mpo status`` adding up throughout); a third with ``learner`` and
``scenes`` is where the learner starts again when the node that held it (and two scene
workers) is SIGKILLed mid-run.

The cluster is this test's own: its own temp dir and ports, so the session's local
Ray (``ray_session``) and any other Ray on the machine are left alone; no ``ray.init``
here, and no ``ray stop`` (which stops every Ray on the machine): the finalizer ends
exactly the processes of this cluster.
"""

from __future__ import annotations

import contextlib
import json
import socket
import subprocess
import time
from pathlib import Path

import pytest
import ray  # noqa: F401  (puts Ray's bundled psutil on the path; no ray.init here)

from learner.app.cli.main import main
from tests.support.helpers import counts_add_up
from tests.support.scripts import load_script

pytestmark = [pytest.mark.ray, pytest.mark.slow]

# the cluster of ``benchmarks/local_cluster.py`` (the chaos benchmark's too)
local_cluster = load_script(
    Path(__file__).resolve().parents[3] / "benchmarks" / "local_cluster.py", "local_cluster"
)
three_nodes = local_cluster.three_nodes

SCENES = 4


def _status(run: Path, capsys) -> dict | None:
    """One reading of ``mpo status --run --json``; None when the learner does not answer."""
    capsys.readouterr()
    if not (run / "learner_address").exists() or main(["status", "--run", str(run), "--json"]):
        return None
    return json.loads(capsys.readouterr().out)


def _live_status(run: Path, job: subprocess.Popen, capsys) -> dict | None:
    """``mpo status --run --json`` of the running job, once every process is placed."""
    while job.poll() is None:
        s = _status(run, capsys)
        if s is not None and len(s["placement"]) == SCENES + 1:
            return s
        time.sleep(0.5)
    return None


def _wait_env_steps(run: Path, capsys, steps: int) -> None:
    """Until ``mpo status`` says the run has ``steps`` env steps."""
    while int((_status(run, capsys) or {}).get("env_steps", 0)) < steps:
        time.sleep(0.5)


@contextlib.contextmanager
def _ended(submit: subprocess.Popen):
    """The job's process is ended when the block is left, also by a failed assertion."""
    try:
        yield
    finally:
        if submit.poll() is None:
            submit.kill()
            submit.communicate()


@pytest.fixture
def scene_node():
    """The two nodes and a third with ``scenes`` only (no learner)."""
    with three_nodes("d", {"scenes": 2}, cpus=2) as cluster:
        yield cluster


def test_learner_on_its_node_and_a_scene_nodes_death(scene_node, tmp_path, capsys):
    """``ray job submit -- mpo train``: the learner on the node with ``learner``, the scene
    workers spread over the nodes. Then every process of the node that holds scene workers
    only is SIGKILLed mid run: Ray places its workers again on the nodes left, the learner
    goes on untouched, ``mpo status`` adds up at every reading and shows every worker placed
    off the dead node within seconds, and the episodes the dead workers had in flight are
    counted lost."""
    nodes = scene_node.nodes(want=3)
    assert len(nodes) == 3, nodes
    head = next(n["node_id"] for n in nodes if n["is_head_node"])
    learner_node = next(n["node_id"] for n in nodes if "learner" in n["resources_total"])
    assert learner_node != head
    doomed = next(
        n["node_id"]
        for n in nodes
        if not n["is_head_node"] and "learner" not in n["resources_total"]
    )
    run = tmp_path / "run"
    # the run is bounded in time, not in env steps, so the new processes of the dead node's
    # workers (placed 3-10 s after the kill) have time to play however fast the machine is:
    # in CI budgets of 40,000 and 60,000 env steps ended before one of them had an episode
    kill_at, seconds = 6_000, 45
    config = tmp_path / "config.yaml"
    config.write_text(json.dumps({"steps_per_round": 2_048, "eval_every": 0}))
    submit = scene_node.submit_train(
        "--steps=100000000", f"--time-limit={seconds}", f"--scenes={SCENES}",
        "--eval-episodes=0", f"--config={config}", f"--out={run}",
    )  # fmt: skip
    readings, back = [], None
    with _ended(submit):
        live = _live_status(run, submit, capsys)
        assert live is not None, "the job ended before every process was placed"
        placed = live["placement"]
        assert placed["learner"]["node_id"] == learner_node
        scene_ids = [f"scene-{i}" for i in range(SCENES)]
        assert len({placed[k]["node_id"] for k in scene_ids}) >= 2, placed  # SPREAD
        assert len({placed[k]["pid"] for k in scene_ids}) == SCENES  # processes of their own
        assert {p["hostname"] for p in placed.values()} == {socket.gethostname()}
        on_doomed = sorted(k for k, p in placed.items() if p["node_id"] == doomed)
        assert on_doomed and "learner" not in on_doomed, placed
        learner_pid = live["placement"]["learner"]["pid"]
        _wait_env_steps(run, capsys, kill_at)
        killed = scene_node.kill_node(scene_node.third)
        t_kill = time.monotonic()
        while submit.poll() is None:
            s = _status(run, capsys)
            if s is not None:
                readings.append(s)
                scenes = {k: p for k, p in s["placement"].items() if k != "learner"}
                if (
                    back is None
                    and len(scenes) == SCENES
                    and all(p["node_id"] != doomed for p in scenes.values())
                ):
                    back = time.monotonic() - t_kill
            time.sleep(0.3)
        out, _ = submit.communicate(timeout=240)
    assert submit.returncode == 0, out[-4000:]
    print(f"scene node ({killed} processes, {on_doomed}) killed; mpo status showed every "
          f"worker placed again {back:.1f} s later ({len(readings)} readings)")  # fmt: skip
    assert back is not None and back < 60
    assert readings and all(counts_add_up(r) for r in readings)
    assert all(r["placement"]["learner"]["pid"] == learner_pid for r in readings)
    summary = json.loads((run / "summary.json").read_text())
    assert summary.get("learner_restarts", []) == []
    placement = summary["placement"]
    assert placement["learner"]["node_id"] == learner_node
    assert all(placement[k]["node_id"] != doomed for k in scene_ids)
    assert sorted(summary["workers"]) == scene_ids
    idle = {k: w["episodes"] for k, w in summary["workers"].items() if w["episodes"] <= 0}
    assert not idle, f"workers with no episode of their own: {idle} (dead node's: {on_doomed})"
    learner_view = {w["worker_id"]: w for w in readings[-1]["workers"]}
    for worker in on_doomed:  # the learner saw a new process of each
        assert learner_view[worker]["restarts"] >= 1, learner_view[worker]
        assert summary["workers"][worker]["node_id"] != doomed
    assert summary["env_steps"] >= 2 * kill_at  # it trained on after the kill
    counts = {**summary["counts"]}
    assert counts_add_up(counts)
    print(f"episodes lost: {counts['episodes_lost']}")
    assert scene_node.stop() == []


@pytest.fixture
def learner_nodes():
    """The two nodes and a third with ``learner`` and ``scenes`` too, where a learner whose
    node died can start again."""
    with three_nodes("c", {"learner": 1, "scenes": 2}) as cluster:
        yield cluster


def test_the_learners_node_dies_and_the_run_goes_on(learner_nodes, tmp_path, capsys):
    """SIGKILL every process of the node that holds the learner and two scene workers, mid
    run: the driver starts the learner again on the other node with ``learner``, from its
    last checkpoint; Ray places the two scene workers again on the nodes left; the run
    reaches its budget, its counts add up, and at most one checkpoint interval is lost."""
    nodes = learner_nodes.nodes(want=3)
    assert len(nodes) == 3, nodes
    temps = {"b": learner_nodes.root / "b", "c": learner_nodes.third}
    run = tmp_path / "run"
    steps, per_round, every = 60_000, 2_048, 2
    config = tmp_path / "config.yaml"
    config.write_text(
        json.dumps({"steps_per_round": per_round, "checkpoint_every": every, "eval_every": 0})
    )
    submit = learner_nodes.submit_train(
        f"--steps={steps}",
        f"--scenes={SCENES}",
        "--eval-episodes=0",
        f"--config={config}",
        f"--out={run}",
    )
    with _ended(submit):
        live = _live_status(run, submit, capsys)
        assert live is not None, "the job ended before every process was placed"
        learner_node = live["placement"]["learner"]["node_id"]
        pid = live["placement"]["learner"]["pid"]
        pids = {k: {p.pid for p in learner_nodes.processes(t)} for k, t in temps.items()}
        doomed = next(k for k in pids if int(pid) in pids[k])
        _wait_env_steps(run, capsys, steps // 3)  # a few checkpoints in
        killed = learner_nodes.kill_node(temps[doomed])
        t_kill = time.monotonic()
        moved = None
        while submit.poll() is None and moved is None:
            s = _status(run, capsys)
            if s is not None:
                where = s["placement"].get("learner", {}).get("node_id")
                if where and where != learner_node:
                    moved = time.monotonic() - t_kill
            time.sleep(0.2)
        out, _ = submit.communicate(timeout=240)
    assert submit.returncode == 0, out[-4000:]
    print(f"node {doomed} ({killed} processes) killed; mpo status saw the learner elsewhere "
          f"{moved:.1f} s later")  # fmt: skip
    summary = json.loads((run / "summary.json").read_text())
    (restart,) = summary["learner_restarts"]
    print(f"learner restart: {restart}")
    assert restart["from_checkpoint"] and restart["seconds"] < 60, restart
    assert restart["error"].startswith("its node died"), restart
    # version_before is the driver's last poll of the dead learner, which may precede the
    # checkpoint it wrote last (then the restored version is the later one): the restored
    # version is past the start and at most ``every`` updates behind that poll
    assert restart["version_after"] > 0, restart
    assert restart["version_before"] - restart["version_after"] <= every, restart
    assert restart["env_steps_lost"] <= every * 2 * per_round + 2_000, restart  # + an episode
    assert moved is not None and moved < 90
    survivors = {n["node_id"] for n in nodes} - {learner_node}
    placement = summary["placement"]
    assert placement["learner"]["node_id"] in survivors
    assert {placement[f"scene-{i}"]["node_id"] for i in range(SCENES)} <= survivors
    assert summary["env_steps"] >= steps
    assert counts_add_up({**summary["counts"]})
    assert learner_nodes.stop() == []
