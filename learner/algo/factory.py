"""The contract every training algorithm meets, and the factory by name.

An algorithm holds one set of networks per policy. Scene runners act with
``actor_weights()`` (numpy, no torch); after each round the trainer hands the
round's complete episodes to ``update``, which trains and bumps ``version``.
The serial trainer and the learner service call exactly these methods.
"""

from __future__ import annotations

from typing import Any, Protocol

from learner.contract.config import TrainConfig
from learner.contract.episode import Episode
from learner.contract.inference import ActorWeights
from learner.contract.mapping import PolicyMapping, PolicySpec


class Algorithm(Protocol):
    name: str
    version: int  # weights version: 0 at start, +1 per update

    def actor_weights(self) -> dict[str, ActorWeights]:
        """Every policy's actor, for acting."""

    def update(self, episodes: list[Episode], progress: float) -> dict[str, float]:
        """Train on a round of complete episodes; ``progress`` in [0, 1] of the
        budget (for schedules). Returns flat statistics, ``"<policy>/<name>"``."""

    def state_dict(self) -> dict[str, Any]:
        """Networks, optimisers, counters and RNG state, for a checkpoint."""

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


def make_algorithm(
    cfg: TrainConfig,
    specs: dict[str, PolicySpec],
    mapping: PolicyMapping,
    device: str = "cpu",
) -> Algorithm:
    if cfg.algo in ("mpo", "ippo"):
        from learner.algo.ppo import PPOAlgorithm

        return PPOAlgorithm(specs, mapping, cfg.ppo, cfg.selector, seed=cfg.seed, device=device)
    if cfg.algo == "maddpg":
        from learner.algo.maddpg import MADDPG

        return MADDPG(specs, mapping, cfg.maddpg, seed=cfg.seed, device=device)
    raise ValueError(f"algo: unknown {cfg.algo!r}")
