"""``mpo train`` distributed: a learner actor and M scene worker actors on Ray.

By default an embedded local Ray instance (no cluster needed); with
``address="auto"`` (or inside ``ray job submit``) the same job on an existing
cluster. The driver only starts the actors, watches the learner's status for
the progress bar, and writes the summary at the end.
"""

from __future__ import annotations

import os
import secrets
import time
from pathlib import Path
from typing import Any

import ray

from learner.actor import LearnerActor
from learner.config import TrainConfig
from learner.evaluate import evaluate
from learner.plots import plot_learning_curve
from learner.rundir import RunDir, atomic_write_bytes
from learner.trainer import build_problem, format_summary, progress_text
from scene_workers.actor import SceneWorkerActor

TOKEN_FILE = "token"
ADDRESS_FILE = "learner_address"  # host:port of the running learner, for mpo status / scale
UNTRAINED = "eval_untrained.json"  # the start-of-run evaluation, kept for --resume


def run_token(run_dir: Path) -> str:
    """The run's gRPC token: made once, kept in the run directory with mode 0600."""
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / TOKEN_FILE
    if path.exists():
        return path.read_text().strip()
    token = secrets.token_urlsafe(32)
    atomic_write_bytes(path, token.encode(), mode=0o600)
    return token


def init_ray(address: str | None) -> bool:
    """Connect to ``address`` or start an embedded instance; True if we started it."""
    if ray.is_initialized():
        return False
    if address is None and os.environ.get("RAY_ADDRESS"):
        address = os.environ["RAY_ADDRESS"]
    if address:
        ray.init(address=address, log_to_driver=False)
        return False
    # workers import user env factories ("pkg.module:Env") from the driver's directory
    path = os.pathsep.join(p for p in (os.getcwd(), os.environ.get("PYTHONPATH", "")) if p)
    ray.init(
        include_dashboard=True,
        log_to_driver=False,
        configure_logging=False,
        runtime_env={"env_vars": {"PYTHONPATH": path}},
    )
    return True


class Job:
    """The actors of one run, and their handles."""

    def __init__(self, cfg: TrainConfig, out: Path, resume: bool, device: str = "cpu"):
        self.cfg = cfg
        self.out = out
        self.token = run_token(out)
        rt = cfg.runtime
        if rt.learner_gpus > 0 and device == "cpu":
            device = "cuda"
        options: dict[str, Any] = {
            "name": "learner",
            "num_cpus": 0,
            "num_gpus": rt.learner_gpus,
            "max_concurrency": 8,
        }
        if "learner" in (ray.cluster_resources() or {}):
            options["resources"] = {"learner": 0.001}
        self.learner = (
            ray.remote(LearnerActor)
            .options(**options)
            .remote(cfg.to_dict(), str(out.resolve()), self.token, resume, device)
        )
        self.address = ray.get(self.learner.address.remote())
        atomic_write_bytes(out / ADDRESS_FILE, self.address.encode())
        self.workers: dict[int, Any] = {}
        self.removed: dict[str, dict[str, Any] | None] = {}  # stats of workers scaled away
        self.scale(cfg.scenes)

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
        for scene_id in sorted(self.workers, reverse=True):
            if scene_id >= scenes:
                self.removed[f"scene-{scene_id}"] = self.stop_worker(scene_id)
        ray.get(self.learner.set_target_scenes.remote(scenes))

    def stop_worker(self, scene_id: int, timeout: float = 60.0) -> dict[str, Any] | None:
        handle = self.workers.pop(scene_id)
        try:
            stats = ray.get(handle.stop.remote(), timeout=timeout)
        except (ray.exceptions.RayError, TimeoutError):
            stats = None
        ray.get(self.learner.forget.remote(f"scene-{scene_id}"))
        ray.kill(handle, no_restart=True)
        return stats

    def status(self) -> dict[str, Any]:
        return ray.get(self.learner.status.remote())

    def wait(self, progress: bool = True) -> dict[str, Any]:
        from tqdm import tqdm

        bar = tqdm(total=self.cfg.steps, unit="step", disable=not progress, dynamic_ncols=True)
        try:
            while True:
                s = self.status()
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
                if s["target_scenes"] != len(self.workers):
                    self.scale(s["target_scenes"])
                time.sleep(self.cfg.runtime.status_interval)
        finally:
            bar.close()

    def shutdown(self) -> dict[str, Any]:
        """Let every worker push what it holds, then stop the learner."""
        refs = {scene_id: h.stop.remote() for scene_id, h in self.workers.items()}
        worker_stats = {}
        for scene_id, ref in sorted(refs.items()):
            try:
                worker_stats[f"scene-{scene_id}"] = ray.get(ref, timeout=60)
            except (ray.exceptions.RayError, TimeoutError) as err:
                worker_stats[f"scene-{scene_id}"] = {"error": str(err)}
        status = ray.get(self.learner.shutdown.remote())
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


def launch(
    cfg: TrainConfig,
    out: Path,
    resume: bool = False,
    device: str = "cpu",
    progress: bool = True,
    address: str | None = None,
) -> dict[str, Any]:
    """Run ``cfg`` to its budget on Ray; returns the summary (also summary.json)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    started = init_ray(address)
    try:
        problem = build_problem(cfg)
        if not resume and cfg.eval_episodes:
            from learner.algo import make_algorithm

            fresh = make_algorithm(cfg, problem.specs, problem.mapping)
            untrained = evaluate(
                cfg.env,
                cfg.env_config,
                problem.mapping,
                fresh.actor_weights(),
                cfg.eval_episodes,
                cfg.seed,
            )
            RunDir(out, tensorboard=False).write_json(UNTRAINED, untrained)
        t0 = time.monotonic()
        job = Job(cfg, out, resume, device)
        job.wait(progress)
        end = job.shutdown()
        wall = time.monotonic() - t0
    finally:
        if started:
            ray.shutdown()
    run = RunDir(out, tensorboard=False)
    untrained = run.read_json(UNTRAINED)
    trained = scripted = {}
    if cfg.eval_episodes:
        trained = evaluate(
            cfg.env, cfg.env_config, problem.mapping, end["weights"], cfg.eval_episodes, cfg.seed
        )
        scripted = evaluate(
            cfg.env, cfg.env_config, problem.mapping, None, cfg.eval_episodes, cfg.seed
        )
    s = end["status"]
    summary = {
        "env_steps": s["trained_env_steps"],
        "updates": end["version"],
        "episodes": s["episodes_trained"],
        "wall_seconds": wall,
        "eval_episodes": cfg.eval_episodes,
        "untrained": untrained,
        "trained": trained,
        "scripted": scripted,
        "counts": {k: s[k] for k in s if k.startswith("episodes_")},
        "rejected_by_reason": s["rejected_by_reason"],
        "workers": end["workers"],
    }
    run.write_json("summary.json", summary)
    plot_learning_curve(run.metrics(), out / "learning_curve.png")
    return summary


__all__ = ["launch", "format_summary", "Job", "init_ray", "run_token"]
