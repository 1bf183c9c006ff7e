"""The scene worker process: a Ray actor hosting exactly one scene. A thin shell
around ``SceneClient``; the scene loop starts in the constructor, so an actor
that Ray restarts after a crash picks up at once, reconnects and carries on."""

from __future__ import annotations

import threading
from typing import Any

import ray

import envs
from learner.config import TrainConfig
from learner.trainer import build_problem, opponent_pool
from scene_workers.client import SceneClient


class SceneWorkerActor:
    def __init__(
        self, scene_id: int, address: str, token: str, cfg_dict: dict[str, Any], tls_ca: str = ""
    ):
        cfg = TrainConfig.from_dict(cfg_dict)
        problem = build_problem(cfg)
        env = envs.make(cfg.env, **cfg.env_config)
        self.client = SceneClient(
            env, problem.mapping, scene_id, cfg.seed, address, token, tls_ca, **opponent_pool(cfg)
        )
        self.result: dict[str, Any] | None = None
        self.error: str | None = None
        self._thread = threading.Thread(target=self._run, daemon=True, name="scene")
        self._thread.start()

    def _run(self) -> None:
        try:
            self.result = self.client.run()
        except Exception as err:  # reported through stats(); the actor stays up
            self.error = f"{type(err).__name__}: {err}"

    def stats(self) -> dict[str, Any]:
        return {
            **self.client.stats,
            "done": not self._thread.is_alive(),
            "error": self.error,
            "node_id": ray.get_runtime_context().get_node_id(),
            "pid": __import__("os").getpid(),
        }

    def stop(self, timeout: float = 30.0) -> dict[str, Any]:
        """Finish the current episode, push it, and stop."""
        self.client.stop()
        self._thread.join(timeout)
        return self.stats()
