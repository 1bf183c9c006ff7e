"""The actors of one distributed run: the learner actor and the scene worker actors, their
start, scaling, failures and shutdown (``Job``), driven by ``learner.app.distributed``."""

from __future__ import annotations

import secrets
import threading
import time
from pathlib import Path
from typing import Any

import ray

from learner.app.summary import (
    log_videos,
    periodic_eval,
    periodic_video,
    progress_bar,
    progress_text,
)
from learner.contract.client import ADDRESS_FILE, OPERATOR_TOKEN_FILE, TOKEN_FILE
from learner.contract.config import TrainConfig
from learner.contract.problem import build_problem
from learner.service.actor import LearnerActor
from learner.service.autoscale import Autoscaler
from learner.service.rundir import RunDir, atomic_write_bytes
from scene_workers.actor import SceneWorkerActor

PLACEMENT_KEYS = ("node_id", "hostname", "pid", "incarnation")  # a worker's placement record
LEARNER_RESTART_TIMEOUT = 300.0  # seconds for a restarted learner to be placed and serve
# seconds shutdown waits for a periodic evaluation still playing (soccer's six 40-episode
# matches take about 1.5 min on 2 busy cores)
EVALUATION_JOIN_SECONDS = 600.0


def run_token(run_dir: Path, name: str = TOKEN_FILE) -> str:
    """A token of the run (``TOKEN_FILE`` or ``OPERATOR_TOKEN_FILE``): made once, kept in
    the run directory with mode 0600 (an empty file gets a new one)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / name
    if path.exists() and path.read_text().strip():
        return path.read_text().strip()
    token = secrets.token_urlsafe(32)
    atomic_write_bytes(path, token.encode(), mode=0o600)
    return token


def _wait_dead(handle, timeout: float = 10.0) -> None:
    """Return once the killed actor ``handle`` answers no more calls."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            ray.get(handle.where.remote(), timeout=1.0)
        except ray.exceptions.RayActorError:
            return
        except ray.exceptions.GetTimeoutError:
            pass
        time.sleep(0.05)


class Job:
    """The actors of one run, and their handles."""

    def __init__(self, cfg: TrainConfig, out: Path, resume: bool, device: str = "cpu"):
        self.cfg = cfg
        self.out = out
        self.token = run_token(out)
        self.operator_token = run_token(out, OPERATOR_TOKEN_FILE)
        rt = cfg.runtime
        if rt.learner_gpus > 0 and device == "cpu":
            device = "cuda"
        self.device = device
        self.learner_restarts: list[dict[str, Any]] = []  # the driver's restarts of it
        self._last_status: dict[str, Any] | None = None  # the learner's, at the last poll
        self._start_learner(resume)
        self.workers: dict[int, Any] = {}
        self.removed: dict[str, dict[str, Any] | None] = {}  # stats of workers scaled away
        self.failed: dict[str, dict[str, Any]] = {}  # workers Ray gave up on: error, restarts
        self._pings: dict[int, Any] = {}  # scene id -> a pending stats() call, to see it die
        self._placing: dict[str, Any] = {}  # worker id -> its where() reply, until it comes
        self._placed: dict[str, dict[str, Any]] = {}  # worker id -> what the learner was told
        self._evaluation: threading.Thread | None = None
        self._closing = threading.Event()  # set at shutdown: the evaluation calls Ray no more
        self._next_eval = cfg.eval_every  # the weights version of the next evaluation
        self._video: threading.Thread | None = None
        self._video_run = RunDir(out, tensorboard=False)  # writes tb/videos
        self._next_video = cfg.video_every  # the weights version of the next video
        self.autoscaler = None
        if rt.autoscale_max:
            self.autoscaler = Autoscaler(
                rt.autoscale_min, rt.autoscale_max, rt.scene_cpus, rt.autoscale_interval
            )
        self.scale(cfg.scenes)

    def _start_learner(
        self, resume: bool, name: str = "learner", timeout: float | None = None
    ) -> None:
        """The learner actor (``resume``: from the run's last checkpoint); its address in
        the run directory, for ``mpo status`` and the scenes outside Ray. ``timeout``:
        seconds to wait for it to be placed and up (None: as long as it takes, as when an
        autoscaler must first add a node), then a ``RuntimeError``."""
        rt = self.cfg.runtime
        options: dict[str, Any] = {
            "name": name,
            "num_cpus": 0,
            "num_gpus": rt.learner_gpus,
            "max_concurrency": 8,
        }
        if "learner" in (ray.cluster_resources() or {}):
            options["resources"] = {"learner": 0.001}
        self.learner = (
            ray.remote(LearnerActor)
            .options(**options)
            .remote(
                self.cfg.to_dict(),
                str(self.out.resolve()),
                self.token,
                resume,
                self.device,
                operator_token=self.operator_token,
            )
        )
        try:
            self.address = ray.get(self.learner.address.remote(), timeout=timeout)
        except ray.exceptions.GetTimeoutError:
            ray.kill(self.learner, no_restart=True)
            need = "a node with the 'learner' resource" if "resources" in options else "a node"
            raise RuntimeError(
                f"the learner did not start again within {timeout:.0f} s (it needs {need}; "
                f"`ray status` shows what the cluster has); continue the run with: "
                f"mpo train --resume {self.out}"
            ) from None
        atomic_write_bytes(self.out / ADDRESS_FILE, self.address.encode())

    def restart_learner(self, err: Exception) -> dict[str, Any]:
        """The learner actor died (its process or its node): start a new one from the last
        checkpoint (from the start when none was written yet), move every scene worker to
        it, and record what was lost: the env steps trained since that checkpoint, and the
        episodes received since (both from the driver's last poll of the dead learner,
        so at least these). ``version_before`` is the version at that poll: the learner may
        have updated and checkpointed after it, and then ``version_after`` is the larger."""
        started = time.monotonic()
        before = self._last_status or {}
        resume = RunDir(self.out, tensorboard=False).latest_checkpoint() is not None
        # Ray keeps a dead actor's name a while: the restarted ones are learner-1, -2, ...
        self._start_learner(
            resume, f"learner-{len(self.learner_restarts) + 1}", LEARNER_RESTART_TIMEOUT
        )
        s = ray.get(self.learner.status.remote())
        for scene_id, handle in self.workers.items():
            if f"scene-{scene_id}" not in self.failed:
                handle.retarget.remote(self.address)
        self._placed, self._pings = {}, {}
        self._placing = {f"scene-{i}": h.where.remote() for i, h in self.workers.items()}
        ray.get(self.learner.set_target_scenes.remote(len(self.workers)))
        for name, record in self.failed.items():
            ray.get(self.learner.worker_failed.remote(name, **record))
        record = {
            "error": _death_reason(err)
            if isinstance(err, ray.exceptions.ActorDiedError)
            else str(err),
            "seconds": time.monotonic() - started,  # from the driver seeing it to the new one up
            "from_checkpoint": resume,
            "version_before": before.get("version"),
            "version_after": s["version"],
            "env_steps_lost": max(before.get("trained_env_steps", 0) - s["trained_env_steps"], 0),
            "episodes_lost": max(before.get("episodes_received", 0) - s["episodes_received"], 0),
        }
        self.learner_restarts.append(record)
        self._last_status = s
        return record

    def start_worker(self, scene_id: int):
        rt = self.cfg.runtime
        options: dict[str, Any] = {
            "name": f"scene-{scene_id}",
            "num_cpus": rt.scene_cpus,
            "max_restarts": rt.worker_max_restarts,
            "max_task_retries": 0,
            "scheduling_strategy": "SPREAD",
            "max_concurrency": 2,
        }
        if "scenes" in (ray.cluster_resources() or {}):
            options["resources"] = {"scenes": 0.001}
        tls_ca = (rt.tls_ca or rt.tls_cert) if rt.tls_cert else ""
        return (
            ray.remote(SceneWorkerActor)
            .options(**options)
            .remote(scene_id, self.address, self.token, self.cfg.to_dict(), tls_ca)
        )

    def scale(self, scenes: int) -> None:
        """Start or stop scene workers until ``scenes`` run (highest ids stop first)."""
        for scene_id in range(scenes):
            if scene_id not in self.workers:
                self.workers[scene_id] = self.start_worker(scene_id)
                self._placing[f"scene-{scene_id}"] = self.workers[scene_id].where.remote()
        for scene_id in sorted(self.workers, reverse=True):
            if scene_id >= scenes:
                self.removed[f"scene-{scene_id}"] = self.stop_worker(scene_id)
        ray.get(self.learner.set_target_scenes.remote(scenes))

    def stop_worker(self, scene_id: int, timeout: float | None = None) -> dict[str, Any] | None:
        """Ask the worker to finish its episode and push it (``runtime.stop_timeout``
        seconds), then end it; the learner records which it did: finished or abandoned."""
        timeout = self.cfg.runtime.stop_timeout if timeout is None else timeout
        handle = self.workers.pop(scene_id)
        self._placing.pop(f"scene-{scene_id}", None)
        try:
            stats = ray.get(handle.stop.remote(timeout), timeout=timeout + 15)
        except (ray.exceptions.RayError, TimeoutError):
            stats = None
        ray.kill(handle, no_restart=True)
        _wait_dead(handle)  # nothing of it may still arrive once the learner counts
        ray.get(self.learner.remove_worker.remote(f"scene-{scene_id}", stats))
        return stats

    def record_placement(self, timeout: float = 0.0) -> bool:
        """Send the learner the node of each worker that has told it; True when all have."""
        if self._placing:
            refs = list(self._placing.values())
            ready, _ = ray.wait(refs, num_returns=len(refs), timeout=timeout)
            told = []
            for name, ref in list(self._placing.items()):
                if ref in ready:
                    del self._placing[name]
                    try:
                        told.append(self._place(name, ray.get(ref)))
                    except ray.exceptions.RayError:
                        pass  # it died before it could answer; a restart answers nothing
            ray.get(told)
        return not self._placing

    def _place(self, name: str, where: dict[str, Any]):
        """Tell the learner where worker ``name``'s process runs (the call's ref)."""
        self._placed[name] = {k: where.get(k) for k in PLACEMENT_KEYS}
        return self.learner.place.remote(name, self._placed[name])

    def _moved(self, name: str, stats: dict[str, Any]) -> bool:
        """Whether a worker's stats name another process than the learner's record of it:
        Ray restarted it (a new pid and incarnation), so the record is sent again."""
        placed = self._placed.get(name)
        return placed is not None and placed != {k: stats.get(k) for k in PLACEMENT_KEYS}

    def autoscale(self) -> None:
        """``--autoscale``: follow the CPUs the cluster has free (``learner.service.autoscale``)."""
        now, placed = time.monotonic(), self.record_placement()
        if not self.autoscaler.due(now, placed):
            return
        free = ray.available_resources().get("CPU", 0.0)
        total = ray.cluster_resources().get("CPU", 0.0)
        want = self.autoscaler.decide(now, len(self.workers), free, total)
        if want != len(self.workers):
            self.scale(want)

    def check_workers(self) -> None:
        """Notice the scene workers Ray gave up on, tell the learner their names and why,
        and go on with the others. Ray restarts a worker whose process died up to
        ``runtime.worker_max_restarts`` times; one whose constructor raised (a broken env
        config) is not restarted. Each worker has one pending ``stats()`` call: it fails
        when the process dies, and then the actor's state says whether Ray will restart it;
        the reply of a restarted one names its new process, which the learner is told."""
        for scene_id, handle in self.workers.items():
            name = f"scene-{scene_id}"
            ref = self._pings.pop(scene_id, None)
            if name in self.failed:
                continue
            if ref is not None and not ray.wait([ref], timeout=0)[0]:
                self._pings[scene_id] = ref  # still starting, or busy
                continue
            try:
                stats = ray.get(ref) if ref is not None else None
                if stats is not None and self._moved(name, stats):
                    if self.learner_restarts:  # Ray gave its new process the first address
                        handle.retarget.remote(self.address)
                    ray.get(self._place(name, stats))  # mpo status shows the new process
            except ray.exceptions.ActorDiedError as err:
                dead, restarts = _given_up(handle, err)
                if dead:
                    self.failed[name] = {"error": _death_reason(err), "restarts": restarts}
                    ray.get(self.learner.worker_failed.remote(name, **self.failed[name]))
                    continue
            except ray.exceptions.RayActorError:
                pass  # unavailable for a moment: ask again
            self._pings[scene_id] = handle.stats.remote()
        if self.workers and len(self.failed) == len(self.workers):
            raise RuntimeError(f"every scene worker failed: {self.failed}")

    def status(self) -> dict[str, Any]:
        try:
            return ray.get(self.learner.status.remote())
        except ray.exceptions.ActorDiedError as err:
            raise self._learner_died(err) from None

    def _learner_died(self, err: Exception) -> RuntimeError:
        restarts = len(self.learner_restarts)
        bound = self.cfg.runtime.learner_max_restarts
        after = f" again, after {restarts} restart(s) (runtime.learner_max_restarts: {bound})"
        return RuntimeError(
            f"the learner died{after if restarts else ''}; continue the run with: "
            f"mpo train --resume {self.out}\n{err}"
        )

    def wait(self, progress: bool = True) -> dict[str, Any]:
        """Drive the run to its end. A learner that dies is restarted from its last
        checkpoint, up to ``runtime.learner_max_restarts`` times (``restart_learner``);
        then the run ends with the advice to resume it."""
        while True:
            try:
                return self._wait(progress)
            except ray.exceptions.ActorDiedError as err:  # from any call to the learner
                if err.actor_id != self.learner._actor_id.hex():
                    raise
                if len(self.learner_restarts) >= self.cfg.runtime.learner_max_restarts:
                    raise self._learner_died(err) from None
                record = self.restart_learner(err)
                print(
                    f"the learner died ({record['error'][:120]}); restarted in "
                    f"{record['seconds']:.1f} s from "
                    + (
                        f"its checkpoint of version {record['version_after']}"
                        if record["from_checkpoint"]
                        else "the start (no checkpoint yet)"
                    )
                    + f", {record['env_steps_lost']} env steps lost"
                    f" ({len(self.learner_restarts)} of {self.cfg.runtime.learner_max_restarts})",
                    flush=True,
                )

    def _poll(self) -> dict[str, Any]:
        """The learner's status, kept as the last one seen (what a restart measures its
        loss against); a learner whose node does not answer for a moment is asked again."""
        while True:
            try:
                self._last_status = ray.get(self.learner.status.remote())
                return self._last_status
            except ray.exceptions.ActorUnavailableError:
                time.sleep(self.cfg.runtime.status_interval)

    def _wait(self, progress: bool) -> dict[str, Any]:
        bar = progress_bar(self.cfg.steps, enabled=progress)
        try:
            while True:
                s = self._poll()
                bar.update(min(s["trained_env_steps"], self.cfg.steps) - bar.n)
                row = {"updates": s["version"], "charts/SPS": s["steps_per_second"]}
                for pid, value in s["policy_return"].items():
                    row[f"{pid}/charts/episodic_return"] = value
                    row[f"{pid}/charts/success_rate"] = s["policy_success"].get(pid, 0.0)
                bar.set_postfix_str(
                    progress_text(row) + f" | lag {s['mean_policy_lag']:.2f}", refresh=False
                )
                if s["done"]:
                    return s
                self.evaluate_now(s["version"])
                self.record_video_now(s["version"], s["trained_env_steps"])
                self.check_workers()
                if s["target_scenes"] != len(self.workers):
                    self.scale(s["target_scenes"])
                if self.autoscaler is not None:
                    self.autoscale()
                else:
                    self.record_placement()
                time.sleep(self.cfg.runtime.status_interval)
        finally:
            bar.close()

    def evaluate_now(self, version: int) -> None:
        """Every ``eval_every`` versions: the newest actors against the scripted players,
        in a thread of the driver (off the learner's update), sent to the learner for the
        next metrics row and the league's ratings."""
        if not self.cfg.eval_every or version < self._next_eval:
            return
        if self._evaluation is not None and self._evaluation.is_alive():
            return
        self._next_eval = version + self.cfg.eval_every
        weights_version, weights = ray.get(self.learner.actor_weights.remote())
        problem = build_problem(self.cfg)

        def run() -> None:
            row, results = periodic_eval(self.cfg, problem, weights)
            row["eval/weights_version"] = weights_version
            if self._closing.is_set():
                return  # the run is over: no update would log it, and Ray may be shut down
            try:
                ray.get(self.learner.log_evaluation.remote(row, results))
            except ray.exceptions.RayError:
                pass  # the learner is gone (end of run or a crash): nothing to log to

        self._evaluation = threading.Thread(target=run, daemon=True, name="evaluation")
        self._evaluation.start()

    def record_video_now(self, version: int, env_steps: int) -> None:
        """Every ``video_every`` versions: an evaluation episode per side rendered with its
        HUD, in a thread of the driver, to TensorBoard (the run ``tb/videos``; the learner
        writes ``tb/``)."""
        if not self.cfg.video_every or version < self._next_video:
            return
        if self._video is not None and self._video.is_alive():
            return
        self._next_video = version + self.cfg.video_every
        _, weights = ray.get(self.learner.actor_weights.remote())
        problem = build_problem(self.cfg)

        def run() -> None:
            videos = periodic_video(self.cfg, problem, weights)
            log_videos(self._video_run, videos, env_steps)

        self._video = threading.Thread(target=run, daemon=True, name="video")
        self._video.start()

    def finish_evaluation(self, timeout: float = EVALUATION_JOIN_SECONDS) -> bool:
        """Before Ray is shut down, at the end of a run or after it failed: wait for an
        evaluation still playing (its row would come after the last update, so it is
        dropped), so that its thread does not outlive Ray: a thread calling into Ray after
        ``ray.shutdown()``, or still running at the interpreter's exit, can crash the
        driver (a SIGSEGV after the summary was written). Returns whether no evaluation is
        left running."""
        self._closing.set()
        if self._evaluation is None:
            return True
        self._evaluation.join(timeout=timeout)
        if self._evaluation.is_alive():
            print(f"the evaluation still plays after {timeout:.0f} s; leaving it", flush=True)
            return False
        return True

    def shutdown(self) -> dict[str, Any]:
        """Let every worker push what it holds, then stop the learner."""
        if self._video is not None:
            self._video.join(timeout=120)
        self._video_run.close()
        self.record_placement(timeout=10.0)
        refs = {
            scene_id: h.stop.remote()
            for scene_id, h in self.workers.items()
            if f"scene-{scene_id}" not in self.failed
        }
        worker_stats, unanswered = {}, {}
        for scene_id, ref in sorted(refs.items()):
            try:
                worker_stats[f"scene-{scene_id}"] = ray.get(ref, timeout=60)
            except (ray.exceptions.RayError, TimeoutError) as err:
                unanswered[f"scene-{scene_id}"] = str(err)
        status = ray.get(self.learner.shutdown.remote())
        for name, error in unanswered.items():  # what the learner knows of each
            worker_stats[name] = {"error": error}
            worker_stats[name].update(unanswered_worker(error, status["workers"].get(name)))
        version, weights = ray.get(self.learner.actor_weights.remote())
        for handle in self.workers.values():
            ray.kill(handle, no_restart=True)
        ray.kill(self.learner, no_restart=True)
        self.workers = {}
        return {
            "status": status,
            "workers": worker_stats,
            "removed": self.removed,
            "version": version,
            "weights": weights,
        }


def unanswered_worker(error: str, learned: dict[str, Any] | None) -> dict[str, Any]:
    """The summary's entry of a worker whose last ``stop`` failed: ``state`` (``restarting``
    when Ray was restarting its process, as a kill shortly before the end leaves it;
    ``unreachable`` otherwise), and the learner's record of it (``episodes`` and ``steps``
    received, ``restarts`` seen, ...; empty when it sent nothing)."""
    state = "restarting" if "is restarting" in error or "RESTARTING" in error else "unreachable"
    return {"state": state, "learner": dict(learned or {})}


def _given_up(handle, err: ray.exceptions.ActorDiedError) -> tuple[bool, int]:
    """``(dead for good, restarts so far)`` of an actor whose call just failed, from the
    actor's state (the state API; without it, only a failed constructor counts as dead)."""
    from ray.util.state import get_actor

    try:
        state = get_actor(handle._actor_id.hex(), address=ray.get_runtime_context().gcs_address)
    except Exception:  # no dashboard, or it did not answer
        state = None
    if state is None:
        return err.actor_init_failed, 0
    return state.state == "DEAD", int(state.num_restarts or 0)


def _death_reason(err: ray.exceptions.ActorDiedError) -> str:
    """One line: the exception its constructor raised, or how its process ended."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    if err.actor_init_failed:
        return lines[-1] if lines else "its constructor raised"
    text = " ".join(lines)
    if "its node has died" in text:  # "... its node has died. Node Id: <hex>"
        rest = text.split("its node has died.", 1)[1].strip()
        node = rest.split()[2].rstrip(".") if rest.startswith("Node Id:") else ""
        return f"its node died ({node})" if node else "its node died"
    if "Worker exit detail:" in text:
        text = text.split("Worker exit detail:", 1)[1].split(" Some common causes", 1)[0]
    return text.strip()[:300]
