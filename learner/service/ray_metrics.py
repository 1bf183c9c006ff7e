"""The learner's numbers as Ray metrics (``ray.util.metrics``), prefixed ``mpo_``.

Ray exports them on each node's metrics port as ``ray_mpo_*``, where the Ray
dashboard's Grafana panels and any Prometheus scrape find them.
"""

from __future__ import annotations

from typing import Any

from ray.util import metrics as m


class RayMetrics:
    def __init__(self) -> None:
        self.env_steps = m.Counter("mpo_env_steps", "accepted env steps", tag_keys=("scene",))
        self.episodes = m.Counter("mpo_episodes", "accepted episodes", tag_keys=("scene",))
        self.rejects = m.Counter("mpo_episodes_rejected", "refused messages", tag_keys=("reason",))
        self.sps = m.Gauge("mpo_steps_per_second", "accepted env steps per second")
        self.version = m.Gauge("mpo_weights_version", "published weights version")
        self.lag = m.Gauge("mpo_policy_lag", "mean versions between acting and training")
        self.buffer = m.Gauge("mpo_buffer_episodes", "episodes waiting in the global buffer")
        self.stale = m.Gauge("mpo_episodes_stale", "episodes dropped for policy lag")
        self.lost = m.Gauge("mpo_episodes_lost", "partial episodes of crashed workers")
        self.ret = m.Gauge("mpo_policy_return", "mean episode return", tag_keys=("policy",))
        self.success = m.Gauge("mpo_policy_success_rate", "success rate", tag_keys=("policy",))
        self.loss = m.Gauge("mpo_loss", "loss statistics", tag_keys=("policy", "stat"))
        self.elo = m.Gauge("mpo_league_elo", "league Elo rating", tag_keys=("player",))
        self.eval = m.Gauge(
            "mpo_eval_success_rate", "success against the scripted players", tag_keys=("agent",)
        )

    def episode(self, worker_id: str, steps: int, episodes: int = 1) -> None:
        """``episodes`` accepted episodes of one worker, ``steps`` env steps in all."""
        tags = {"scene": worker_id}
        self.env_steps.inc(steps, tags=tags)
        self.episodes.inc(episodes, tags=tags)

    def rejected(self, reason: str) -> None:
        self.rejects.inc(1, tags={"reason": reason})

    def update(self, row: dict[str, Any], status: dict[str, Any]) -> None:
        self.sps.set(status["steps_per_second"])
        self.version.set(status["version"])
        self.lag.set(status["mean_policy_lag"])
        self.buffer.set(status["episodes_buffered"])
        self.stale.set(status["episodes_stale"])
        self.lost.set(status["episodes_lost"])
        for key, value in row.items():
            if not isinstance(value, int | float) or value is None:
                continue
            pid, _, rest = key.partition("/")
            if rest == "charts/episodic_return":
                self.ret.set(value, tags={"policy": pid})
            elif rest == "charts/success_rate":
                self.success.set(value, tags={"policy": pid})
            elif pid == "league" and rest.endswith("/elo"):
                self.elo.set(value, tags={"player": rest[: -len("/elo")]})
            elif pid == "eval" and rest.endswith("/success_rate"):
                self.eval.set(value, tags={"agent": rest[: -len("/success_rate")]})
            elif rest.startswith("losses/"):
                self.loss.set(value, tags={"policy": pid, "stat": rest[len("losses/") :]})
