"""The scene worker process: a Ray actor hosting exactly one scene. A thin shell
around ``SceneClient``; the scene loop starts in the constructor, so an actor
that Ray restarts after a crash picks up at once, reconnects and carries on."""

from __future__ import annotations

import threading
from typing import Any

from learner.contract.config import TrainConfig
from learner.contract.placement import where
from scene_workers.standalone import make_scene_client


class SceneWorkerActor:
    def __init__(
        self, scene_id: int, address: str, token: str, cfg_dict: dict[str, Any], tls_ca: str = ""
    ):
        cfg = TrainConfig.from_dict(cfg_dict)
        self.client = make_scene_client(cfg, scene_id, address, token, tls_ca)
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
            **self.where(),  # node_id, hostname, pid, incarnation: the driver's ping sees a restart
            # episodes started so far, numbered across restarts (a scaled-away worker's
            # count of abandoned episodes is this minus what the learner received)
            "episode_index": self.client.runner.episode_index,
        }

    def where(self) -> dict[str, Any]:
        """The node, host and pid of this worker process, and its incarnation (the run's
        placement record: a process Ray restarted has a new pid and a new incarnation)."""
        return {**where(), "incarnation": self.client.incarnation}

    def stop(self, timeout: float = 30.0) -> dict[str, Any]:
        """Finish the current episode, push it, and stop; the stats after at most
        ``timeout`` seconds (``done`` False: it was still at it, and will be killed)."""
        self.client.stop()
        self._thread.join(timeout)
        return self.stats()

    def retarget(self, address: str) -> None:
        """The learner was restarted at ``address``: talk to it from now on."""
        self.client.retarget(address)
