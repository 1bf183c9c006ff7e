"""Faults the distributed run survives, each asserted with numbers:

- chaos: scene workers SIGKILLed during a run; it reaches its budget, training never
  pauses for as long as a restart takes, and exactly one episode is lost per kill;
- the learner SIGKILLed: ``mpo train --resume`` goes on from the last checkpoint with
  the same weights version, optimiser state and counters;
- a kill during a checkpoint write leaves the previous checkpoint whole;
- a scene worker that crashes at start is given up on after its restarts, by name, and
  the run goes on with the others;
- the network between a scene and the learner drops for a while: the scene retries with
  a growing backoff, resumes, and no episode is lost or trained twice.

Restart and resume times are printed here; ``benchmarks/faults.py`` measures them.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import ray
import torch
import yaml

import envs
import scene_workers.client as scene_client
from learner.app.job import Job
from learner.contract.client import LearnerClient
from learner.service.rundir import RunDir, atomic_torch_save
from learner.service.server import serve
from tests.support.helpers import TOY, counts_add_up, toy_cfg, toy_core

pytestmark = [pytest.mark.ray, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[3]


def _until(check, timeout: float, what: str, every: float = 0.1):
    deadline = time.monotonic() + timeout
    while True:
        value = check()
        if value:
            return value
        assert time.monotonic() < deadline, f"timed out after {timeout:.0f}s: {what}"
        time.sleep(every)


def _data_waits(run_dir: Path) -> list[float]:
    """Seconds the learner waited for a round between updates, from its own clock: the
    time between two updates less the second one's own duration."""
    rows = RunDir(run_dir, tensorboard=False).metrics()
    return [
        b["time"] - a["time"] - b["charts/update_seconds"]
        for a, b in zip(rows, rows[1:], strict=False)
    ]


# -- chaos: scene workers killed during a run ----------------------------------------------
def test_chaos_killed_workers_lose_one_episode_each(ray_session, tmp_path):
    budget = 40_000
    cfg = toy_cfg(
        steps=budget,
        steps_per_round=500,
        checkpoint_every=20,
        max_policy_lag=2,
        runtime={"buffer_rounds": 2.0},
    )
    out = tmp_path / "run"
    job = Job(cfg, out, resume=False)
    restart: list[float] = []  # seconds from each SIGKILL to the new process's first episode
    try:
        for n, at in enumerate((0.2, 0.45, 0.7)):  # kill points as fractions of the budget
            name = f"scene-{n % 2}"
            _until(
                lambda at=at: job.status()["trained_env_steps"] >= at * budget,
                120,
                f"training to {at:.0%} of the budget",
            )
            before = job.status()
            assert not before["done"], "the run ended before every kill was made"
            restarts = before["workers"][name]["restarts"]
            pid = ray.get(job.workers[n % 2].stats.remote(), timeout=30)["pid"]
            os.kill(pid, signal.SIGKILL)  # a pid of our own actor
            killed = time.monotonic()
            back = _until(
                lambda name=name, r=restarts: (
                    (s := job.status())["workers"][name]["restarts"] > r and s
                ),
                90,
                f"{name} to come back",
                every=0.05,
            )
            restart.append(time.monotonic() - killed)
            assert not back["done"], f"the run ended before {name}'s restart was seen"
        final = job.wait(progress=False)
    finally:
        end = job.shutdown()
    status = end["status"]
    waits = _data_waits(out)
    print(f"restarts (SIGKILL -> first episode of the new process): {restart}")
    print(f"longest wait for a round: {max(waits):.2f}s over {len(waits) + 1} updates")
    assert final["done"] and status["trained_env_steps"] >= budget
    assert status["episodes_lost"] == len(restart) == 3
    assert status["workers"]["scene-0"]["restarts"] == 2
    assert status["workers"]["scene-1"]["restarts"] == 1
    for name, w in status["workers"].items():
        # every episode index reached the learner once: what a killed process had played
        # but not pushed was played again by the next one (same index, same seed)
        assert w["episodes"] == w["next_episode_index"], name
    assert status["episodes_rejected"] == status["episodes_duplicate"] == 0
    assert counts_add_up(status)
    # the other scene kept the learner going while one restarted
    assert max(waits) < min(restart), (max(waits), restart)


def test_a_restarted_worker_is_placed_with_its_new_pid(ray_session, tmp_path, capsys):
    """After Ray restarts a SIGKILLed scene worker, the placement record (``mpo status
    --json``) names the new process, never the dead one beside a restart count."""
    cfg = toy_cfg(steps=10**7, steps_per_round=400, runtime={"buffer_rounds": 2.0})
    out = tmp_path / "run"
    job = Job(cfg, out, resume=False)
    try:
        assert job.record_placement(timeout=60)
        _until(lambda: job.status()["workers"].get("scene-0"), 60, "scene-0's first episode")
        old = job.status()["placement"]["scene-0"]
        assert old["pid"] == ray.get(job.workers[0].stats.remote(), timeout=30)["pid"]
        os.kill(old["pid"], signal.SIGKILL)  # a pid of our own actor
        seen_dead = []  # statuses that showed the dead pid after the restart was counted

        def placed_anew():
            job.check_workers()  # what the driver's wait loop does
            s = job.status()
            where = s["placement"].get("scene-0")
            restarted = s["workers"]["scene-0"]["restarts"] >= 1
            if restarted and where is not None and where["pid"] == old["pid"]:
                seen_dead.append(where)
            return restarted and where is not None and where["pid"] != old["pid"] and s

        s = _until(placed_anew, 120, "scene-0 back, placed with its new pid", every=0.05)
        new = ray.get(job.workers[0].stats.remote(), timeout=30)
        assert s["placement"]["scene-0"]["pid"] == new["pid"] != old["pid"]
        assert s["placement"]["scene-0"]["node_id"] == new["node_id"]
        assert s["placement"]["scene-1"] == job.status()["placement"]["scene-1"]
        assert not seen_dead, seen_dead
        from learner.app.cli.main import main

        capsys.readouterr()
        assert main(["status", "--run", str(out), "--json"]) == 0
        shown = json.loads(capsys.readouterr().out)
        assert int(shown["placement"]["scene-0"]["pid"]) == new["pid"]
        assert int(next(w for w in shown["workers"] if w["worker_id"] == "scene-0")["restarts"])
    finally:
        job.shutdown()


# -- the learner killed; mpo train --resume ---------------------------------------------------
def _mpo(*args: str) -> subprocess.Popen:
    """``mpo`` in a subprocess with its own embedded Ray (never this session's)."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return subprocess.Popen(
        [sys.executable, "-m", "learner", *args, "--no-progress"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _same(a, b, where: str = "") -> None:
    """``a`` and ``b`` hold equal values: tensors element for element, dicts key for key."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and torch.equal(a, b), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for key in a:
            _same(a[key], b[key], f"{where}/{key}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    else:
        assert a == b, (where, a, b)


def _address(run: Path) -> str | None:
    path = run / "learner_address"
    return path.read_text().strip() if path.exists() else None


def test_killed_learner_is_restarted_by_the_driver(ray_session, tmp_path):
    """SIGKILL the learner twice: each time the driver starts a new one from the last
    checkpoint, moves the scene workers to it, and the run reaches its budget with no
    command typed; each restart loses at most one checkpoint interval of env steps."""
    budget, per_round, every = 16_000, 400, 3
    cfg = toy_cfg(
        steps=budget,
        steps_per_round=per_round,
        checkpoint_every=every,
        runtime={"buffer_rounds": 2.0, "learner_max_restarts": 2},
    )
    out = tmp_path / "run"
    job = Job(cfg, out, resume=False)
    kills, errors = [], []

    def killer():
        try:
            for at in (0.3, 0.6):  # fractions of the budget: the second after the restart
                _until(
                    lambda at=at: (
                        (job._last_status or {}).get("trained_env_steps", 0) >= at * budget
                        and len(job.learner_restarts) == len(kills)
                    ),
                    180,
                    f"{at:.0%} of the budget",
                    every=0.05,
                )
                pid = ray.get(job.learner.pid.remote(), timeout=30)
                os.kill(pid, signal.SIGKILL)  # the LearnerActor process of our own Ray
                kills.append(pid)

        except BaseException as err:  # noqa: BLE001 (seen by the test below)
            errors.append(err)

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    try:
        final = job.wait(progress=False)
    finally:
        thread.join(timeout=60)
        end = job.shutdown()
    assert not errors, errors
    status = end["status"]
    print(f"learner restarts: {job.learner_restarts}")
    assert len(kills) == len(job.learner_restarts) == 2 and kills[0] != kills[1]
    for record in job.learner_restarts:
        assert record["from_checkpoint"] and record["seconds"] < 60, record
        # version_before is the driver's last poll of the learner, which may precede the
        # checkpoint written last: the restored version can be past it
        assert record["version_after"] > 0, record
        # at most the updates of one checkpoint interval are lost (all of it when the kill
        # came between an update and its checkpoint), each of at most the buffer's room
        # (buffer_rounds x steps_per_round env steps, and one episode of 8 over a promise)
        assert record["version_before"] - record["version_after"] <= every, record
        assert record["env_steps_lost"] <= every * (2 * per_round + 8), record
    assert final["done"] and status["trained_env_steps"] >= budget
    assert counts_add_up(status)
    for name, stats in end["workers"].items():
        assert stats["retargets"] == 2 and stats["error"] is None, (name, stats)
    # the run directory's address is the last learner's
    assert (out / "learner_address").read_text().strip() == job.address


def test_learner_killed_resumes_from_its_checkpoint(tmp_path):
    run = tmp_path / "run"
    # no restart by the driver (runtime.learner_max_restarts 0): the run ends and says how
    # to resume it
    cfg = toy_cfg(
        steps=10**7,
        steps_per_round=400,
        runtime={"buffer_rounds": 2.0, "learner_max_restarts": 0},
    )
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(cfg.to_dict()))
    first = _mpo("train", "--config", str(config), "--out", str(run))
    try:
        address = _until(lambda: _address(run), 120, "the learner's address")
        client = LearnerClient(address, (run / "token").read_text().strip())
        _until(lambda: client.status().version >= 3, 120, "three updates")
        pid = client.status().placement["learner"].pid
        client.close()
        os.kill(pid, signal.SIGKILL)  # the LearnerActor process of our own subprocess
        log, _ = first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode != 0
    assert f"continue the run with: mpo train --resume {run}" in log, log[-4000:]  # untruncated
    saved = RunDir(run, tensorboard=False).load_checkpoint()
    version = saved["algo"]["version"]
    assert version >= 2  # the checkpoint of update 3 may have been cut short by the kill

    (run / "learner_address").unlink()
    more = saved["counters"]["env_steps"] + 3 * cfg.steps_per_round
    started = time.monotonic()
    second = _mpo("train", "--resume", str(run), "--steps", str(more))
    try:
        address = _until(lambda: _address(run), 120, "the resumed learner's address", 0.02)
        up = time.monotonic() - started
        client = LearnerClient(address, (run / "operator_token").read_text().strip())
        reply = client.checkpoint()  # the state it resumed with, written out (an operator call)
        resumed = torch.load(reply.path, map_location="cpu", weights_only=False)
        s = client.status()
        client.close()
        first_update = _until(
            lambda: (
                any(r["updates"] > version for r in RunDir(run, tensorboard=False).metrics())
                and time.monotonic() - started
            ),
            180,
            "the first update after the resume",
            0.05,
        )
        log, _ = second.communicate(timeout=300)
    finally:
        if second.poll() is None:
            second.kill()
    print(f"resume: learner up {up:.1f}s, first new update {first_update:.1f}s after start")
    assert second.returncode == 0, log[-3000:]
    # no episode had come when it was written, so it is exactly the state loaded
    assert s.env_steps == saved["counters"]["env_steps"]
    # the counts go on from the checkpoint's (its buffered episodes counted lost)
    kept = saved["episodes"]["counts"]
    assert s.episodes_received == kept["received"] and s.episodes_lost == kept["lost"]
    assert s.episodes_trained == kept["trained"] == saved["counters"]["episodes"]
    assert reply.version == s.version == version
    _same(saved["algo"], resumed["algo"], "algo")  # weights, Adam moments and steps, rngs
    assert saved["algo"]["optims"]["walker"]["state"][0]["step"] > 0
    _same(saved["counters"], resumed["counters"], "counters")
    _same(saved["episode_index"], resumed["episode_index"], "episode_index")
    # and it went on from there: one metrics line per update, none twice
    rows = RunDir(run, tensorboard=False).metrics()
    assert [r["updates"] for r in rows] == list(range(1, rows[-1]["updates"] + 1))
    after = rows[version]  # the line of update version + 1
    assert after["charts/env_steps"] > saved["counters"]["env_steps"]
    assert after["episodes"] > saved["counters"]["episodes"]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["env_steps"] >= more and summary["updates"] == rows[-1]["updates"]
    assert not list((run / "checkpoints").glob(".*"))  # no partial write left behind


# -- a kill during a checkpoint write ------------------------------------------------------
WRITER = """
import sys, torch
from learner.service.rundir import RunDir
run = RunDir(sys.argv[1], tensorboard=False)
for i in range(1, 10_000):
    run.save_checkpoint({"i": i, "blob": torch.full((4_000_000,), float(i))}, i)
    print(i, flush=True)
"""


def test_kill_during_checkpoint_write_keeps_the_previous_one(tmp_path, monkeypatch):
    run = tmp_path / "run"
    writer = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(run)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    ckpt = run / "checkpoints"
    try:

        def writing_latest():  # a temp file of latest.pt from the third save on
            if not (ckpt / "ckpt-000003.pt").exists():
                return False
            return any(p.name.startswith(".latest.pt.") for p in ckpt.iterdir())

        _until(writing_latest, 120, "a write of latest.pt in progress", every=0.002)
        writer.send_signal(signal.SIGKILL)  # our own subprocess, in the middle of the write
        printed, _ = writer.communicate(timeout=30)
    finally:
        if writer.poll() is None:
            writer.kill()
    done = int(printed.split()[-1])  # the last save that returned
    partial = [p for p in ckpt.iterdir() if p.name.startswith(".latest.pt.")]
    assert len(partial) == 1
    state = RunDir(run, tensorboard=False).load_checkpoint()
    assert state["i"] == done and torch.equal(state["blob"], torch.full((4_000_000,), done))
    _same(state, torch.load(ckpt / f"ckpt-{done:06d}.pt", weights_only=False))
    removed = RunDir(run, tensorboard=False).remove_partial_writes()
    assert removed == partial and not any(p.name.startswith(".") for p in ckpt.iterdir())

    # the same in this process: a write that fails half way changes nothing
    before = (ckpt / "latest.pt").read_bytes()

    class Killed(BaseException):
        pass

    def half_then_fail(obj, f):
        f.write(b"x" * 1000)
        raise Killed

    monkeypatch.setattr(torch, "save", half_then_fail)
    with pytest.raises(Killed):
        atomic_torch_save({"i": -1}, ckpt / "latest.pt")
    assert (ckpt / "latest.pt").read_bytes() == before
    assert not any(p.name.startswith(".") for p in ckpt.iterdir())


# -- a scene worker that crashes at start --------------------------------------------------
def test_crash_looping_worker_is_given_up_by_name(ray_session, tmp_path, capsys):
    budget = 20_000
    cfg = toy_cfg(
        env="tests.support.faulty_env:BrokenWalkEnv",
        env_config={"broken": {"scene-1": "exit", "scene-2": "raise"}},
        scenes=3,
        steps=budget,
        steps_per_round=400,
        runtime={"buffer_rounds": 20.0, "worker_max_restarts": 2},
    )
    out = tmp_path / "run"
    job = Job(cfg, out, resume=False)
    try:
        _until(lambda: (job.check_workers(), len(job.failed) == 2)[1], 180, "two failures", 0.3)
        from learner.app.cli.main import main

        assert main(["status", "--run", str(out)]) == 0
        shown = capsys.readouterr().out
        final = job.wait(progress=False)
    finally:
        end = job.shutdown()
    failed = end["status"]["failed_workers"]
    assert sorted(failed) == ["scene-1", "scene-2"]
    assert failed["scene-1"]["restarts"] == 2  # runtime.worker_max_restarts, then given up
    assert failed["scene-1"]["error"]  # how its process ended, in Ray's words
    assert failed["scene-2"] == {"restarts": 0, "error": "ValueError: broken env in scene-2"}
    assert "scene-1      FAILED after 2 restarts" in shown
    assert "scene-2      FAILED after 0 restarts: ValueError: broken env in scene-2" in shown
    # the run went on with scene-0 to its budget
    status = end["status"]
    assert final["done"] and status["trained_env_steps"] >= budget
    assert sorted(status["workers"]) == ["scene-0"] and sorted(end["workers"]) == ["scene-0"]
    assert status["workers"]["scene-0"]["restarts"] == 0 and counts_add_up(status)


# -- the network drops ---------------------------------------------------------------------
class Relay:
    """A TCP relay from a port of 127.0.0.1 to the learner's: ``cut()`` closes the port
    and every connection through it, ``restore()`` opens the same port again."""

    def __init__(self, target_port: int):
        self.target = ("127.0.0.1", target_port)
        probe = socket.socket()
        probe.bind(("127.0.0.1", 0))
        self.port = probe.getsockname()[1]
        probe.close()
        self._conns: list[socket.socket] = []
        self._lock = threading.Lock()
        self._open = False
        self.restore()

    def restore(self) -> None:
        listener = socket.socket()
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind(("127.0.0.1", self.port))
        listener.listen(16)
        listener.settimeout(0.1)
        self._open = True
        self._thread = threading.Thread(target=self._accept, args=(listener,), daemon=True)
        self._thread.start()

    def cut(self) -> None:
        self._open = False
        self._thread.join()
        with self._lock:
            for c in self._conns:
                try:
                    c.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                c.close()
            self._conns.clear()

    def _accept(self, listener: socket.socket) -> None:
        while self._open:
            try:
                down, _ = listener.accept()
            except TimeoutError:
                continue
            up = socket.create_connection(self.target)
            with self._lock:
                self._conns += [down, up]
            for a, b in ((down, up), (up, down)):
                threading.Thread(target=self._pump, args=(a, b), daemon=True).start()
        listener.close()

    @staticmethod
    def _pump(src: socket.socket, dst: socket.socket) -> None:
        try:
            while data := src.recv(1 << 16):
                dst.sendall(data)
        except OSError:
            pass


class RecordingBackoff(scene_client.Backoff):
    waits: list[tuple[str, float]] = []

    def wait(self, stop):
        RecordingBackoff.waits.append((threading.current_thread().name, self.delay))
        super().wait(stop)


def test_network_drop_retries_with_backoff_and_trains_nothing_twice(tmp_path, monkeypatch):
    core = toy_core(tmp_path, steps=10**7, steps_per_round=200, max_policy_lag=10**6)
    server, port = serve(core, "tok", "127.0.0.1", 0)
    relay = Relay(port)
    index_of: dict[int, int] = {}  # id of an episode at the door -> its index
    accepted: list[int] = []
    trained: list[int] = []
    ingest, update = core.ingest, core.algo.update

    def recording_ingest(ep, incarnation="", episode_index=-1):
        index_of[id(ep)] = episode_index  # before: the training thread may take it at once
        result = ingest(ep, incarnation, episode_index)
        if result == "accepted":
            accepted.append(episode_index)
        return result

    def recording_update(episodes, progress):
        trained.extend(index_of[id(ep)] for ep in episodes)
        return update(episodes, progress)

    monkeypatch.setattr(core, "ingest", recording_ingest)
    monkeypatch.setattr(core.algo, "update", recording_update)
    monkeypatch.setattr(scene_client, "Backoff", RecordingBackoff)
    RecordingBackoff.waits = []
    stop = threading.Event()
    learner = threading.Thread(target=core.train_forever, args=(stop,), daemon=True)
    learner.start()
    client = scene_client.SceneClient(
        envs.make(TOY), core.problem.mapping, 0, 0, f"127.0.0.1:{relay.port}", "tok"
    )
    scene = threading.Thread(target=client.run, daemon=True)
    scene.start()
    try:
        for outage in (4.0, 1.0):  # seconds the port stays closed
            got = core.status()["episodes_received"]
            _until(lambda g=got: core.status()["episodes_received"] >= g + 100, 60, "episodes")
            relay.cut()
            time.sleep(outage)
            RecordingBackoff.waits.append(("restored", 0.0))
            relay.restore()
        _until(lambda: core.status()["episodes_received"] >= got + 200, 60, "episodes after")
    finally:
        client.stop()
        scene.join(timeout=30)
        stop.set()
        learner.join(timeout=30)
        server.stop(grace=0)
        relay.cut()
    s = core.status()
    played = client.stats["episodes"]
    # the push stream retried with growing waits while the port was closed, and started
    # small again at the second outage
    marks = [name for name, _ in RecordingBackoff.waits if name in ("push", "restored")]
    first, second = "".join(m[0] for m in marks).split("r")[:2]  # "ppppp" per outage
    waits = [d for name, d in RecordingBackoff.waits if name == "push"]
    print(f"push retries {len(first)} + {len(second)}, waits {waits}")
    assert len(first) >= 4 and waits[:4] == [0.1, 0.2, 0.4, 0.8]
    assert waits[: len(first)] == sorted(waits[: len(first)])
    assert len(second) >= 2 and waits[len(first) : len(first) + 2] == [0.1, 0.2]
    assert client.stats["reconnects"] >= len(waits) and client.stats["resent"] > 0
    # every episode played reached the learner once; re-sends were dropped as duplicates
    assert sorted(accepted) == list(range(played)) and played >= 200
    # a duplicate can only come from a re-send (a re-sent episode the learner never got is
    # not one, so there may be none)
    assert s["episodes_duplicate"] <= client.stats["resent"]
    assert s["episodes_received"] == played + s["episodes_duplicate"]
    # nothing trained twice: what was trained and what is still buffered are all of them
    assert len(trained) == len(set(trained)) == s["episodes_trained"] > 0
    buffered = sorted(index_of[id(ep)] for ep in core._buffer)
    assert sorted(trained + buffered) == sorted(accepted)
    assert counts_add_up(s)


def test_a_metrics_line_cut_short_is_no_row_and_a_resume_drops_it(tmp_path):
    """A reader that meets a row still being written (or one a kill cut short) sees the rows
    before it; truncating on resume drops it, and the next row starts a line of its own."""
    rundir = RunDir(tmp_path, tensorboard=False)
    for updates in (1, 2):
        rundir.log({"updates": updates, "charts/env_steps": 100 * updates})
    with open(tmp_path / "metrics.jsonl", "a") as f:
        f.write('{"updates": 3, "charts/env_st')  # the start of a row, as a kill leaves it
    assert [r["updates"] for r in rundir.metrics()] == [1, 2]
    rundir.truncate_metrics(2)
    rundir.log({"updates": 3, "charts/env_steps": 300})
    assert [r["updates"] for r in rundir.metrics()] == [1, 2, 3]
    assert (tmp_path / "metrics.jsonl").read_text().count("\n") == 3
