"""The learner service process: a Ray actor hosting the gRPC server, the
learner core and its training thread. A thin shell: the logic is ``LearnerCore``."""

from __future__ import annotations

import os
import threading
from typing import Any

import ray

from learner.algo.factory import make_algorithm
from learner.contract.config import TrainConfig
from learner.contract.placement import where
from learner.contract.problem import build_problem
from learner.service.core import LearnerCore
from learner.service.rundir import RunDir
from learner.service.server import serve
from learner.service.warm_start import warm_start


class LearnerActor:
    def __init__(
        self,
        cfg_dict: dict[str, Any],
        run_dir: str,
        token: str,
        resume: bool,
        device: str = "cpu",
        operator_token: str = "",
    ):
        import torch

        self.cfg = TrainConfig.from_dict(cfg_dict)
        if device == "cpu":
            torch.set_num_threads(self.cfg.runtime.learner_threads)
        problem = build_problem(self.cfg)
        algo = make_algorithm(self.cfg, problem.specs, problem.mapping, device)
        run = RunDir(run_dir)
        if resume:
            run.remove_partial_writes()  # what a kill during a write left behind
        state = run.load_checkpoint() if resume else None
        if not resume:
            run.write_config(self.cfg.to_dict())
        from learner.service.ray_metrics import RayMetrics

        warm = None if resume else warm_start(self.cfg, problem, algo, run)
        elapsed = warm["imitation/seconds"] if warm else 0.0
        self.core = LearnerCore(self.cfg, algo, problem, run, RayMetrics(), state, elapsed)
        self.core.place("learner", where())
        self.ranks = None
        if self.cfg.runtime.learner_ranks > 1:  # after a resume restored the state they copy
            from learner.service.ranks import RankGroup, helper_options

            self.ranks = RankGroup(self.cfg, algo, device, helper_options(self.cfg.runtime))
            algo.trainer = self.ranks
        rt = self.cfg.runtime
        self.server, self.port = serve(
            self.core,
            token,
            rt.host,
            rt.port,
            rt.max_episode_bytes,
            rt.tls_cert,
            rt.tls_key,
            max_workers=rt.max_calls + 4,
            operator_token=operator_token,
        )
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self.core.train_forever, args=(self._stop,), daemon=True, name="train"
        )
        self._thread.start()

    def address(self) -> str:
        host = self.cfg.runtime.host
        if host in ("0.0.0.0", "::", ""):
            host = ray.util.get_node_ip_address()
        return f"{host}:{self.port}"

    def pid(self) -> int:
        return os.getpid()

    def status(self) -> dict[str, Any]:
        return self.core.status()

    def actor_weights(self):
        return self.core.algo.version, self.core.algo.actor_weights()

    def set_target_scenes(self, scenes: int) -> None:
        self.core.target_scenes = scenes

    def log_evaluation(self, row: dict[str, Any], results: dict[str, Any]) -> None:
        self.core.log_evaluation(row, results)

    def worker_failed(self, worker_id: str, error: str, restarts: int) -> None:
        self.core.worker_failed(worker_id, error, restarts)

    def place(self, name: str, where: dict[str, Any]) -> None:
        self.core.place(name, where)

    def remove_worker(self, worker_id: str, stats: dict[str, Any] | None) -> dict[str, Any]:
        return self.core.remove_worker(worker_id, stats)

    def shutdown(self) -> dict[str, Any]:
        """Drain (health NOT_SERVING), stop training, write a last checkpoint, close the
        server."""
        self.server.drain()
        self.core.stop()
        self._stop.set()
        self._thread.join(timeout=120)
        self.core.checkpoint()
        if self.ranks is not None:
            self.ranks.close()
        self.core.run.close()
        self.server.stop(grace=1.0)
        return self.core.status()
