"""The ``imitation`` warm start of a fresh run: play ``imitation.episodes`` episodes with
every agent the env's scripted player, then clone them into the policies
(``learner.algo.imitation.fit``) before the first update. The serial trainer and the learner
service call ``warm_start`` alike, once, when a run starts (a resumed run has its weights).

The demonstrations are seeded apart from training and evaluation (their own seed sequence
of the run seed); with a population, member ``k`` plays the episodes ``i`` with ``i % P == k``
as scene ``k``, so every member clones the same number of episodes.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

import envs
from learner.algo.imitation import fit
from learner.contract.config import ConfigError, TrainConfig
from learner.contract.problem import has_scripted
from learner.contract.runner import SceneRunner

log = logging.getLogger(__name__)
IMITATION_FILE = "imitation.json"  # the warm start's statistics, in the run directory
DEMO_STREAM = 0xDE30  # the demonstrations' branch of the run's seed sequence


def demo_seed(seed: int) -> int:
    return int(np.random.SeedSequence([seed, DEMO_STREAM]).generate_state(1)[0])


def demonstrations(cfg: TrainConfig, problem) -> list:
    """``imitation.episodes`` episodes, every agent scripted."""
    if not has_scripted(cfg.env, problem.agents):
        raise ConfigError(f"imitation.episodes: env {cfg.env!r} has no scripted players")
    population = problem.mapping.population
    runners = []
    for member in range(population):
        env = envs.make(cfg.env, **cfg.env_config)
        runners.append(
            SceneRunner(env, problem.mapping, member, demo_seed(cfg.seed), worker_id="demos")
        )
    players = [{a: envs.scripted(cfg.env, a) for a in problem.agents} for _ in runners]
    try:
        return [
            runners[i % population].run_episode(scripted=players[i % population])
            for i in range(cfg.imitation.episodes)
        ]
    finally:
        for r in runners:
            r.env.close()


def warm_start(cfg: TrainConfig, problem, algo, run=None) -> dict[str, Any] | None:
    """Clone the scripted players into ``algo`` when ``imitation.episodes`` > 0; the
    statistics (``"<policy>/imitation/<name>"``, ``imitation/env_steps``,
    ``imitation/seconds``), also written to ``IMITATION_FILE`` of the ``RunDir`` ``run``;
    None when off."""
    if cfg.imitation.episodes <= 0:
        return None
    t0 = time.monotonic()
    episodes = demonstrations(cfg, problem)
    played = time.monotonic() - t0
    rng = np.random.default_rng(demo_seed(cfg.seed))
    stats = fit(algo, episodes, cfg.imitation, rng)
    stats["imitation/episodes"] = float(len(episodes))
    stats["imitation/env_steps"] = float(sum(ep.num_steps for ep in episodes))
    stats["imitation/play_seconds"] = played
    stats["imitation/seconds"] = time.monotonic() - t0
    log.info("imitation warm start: %s", stats)
    if run is not None:
        run.write_json(IMITATION_FILE, stats)
    return stats
