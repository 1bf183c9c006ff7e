"""One PPO policy for both walkers of the toy scene, and a round of its episodes with the
selector's choice: the batch-level tests of the selector's and PPO's options."""

from __future__ import annotations

import envs
from learner.algo.factory import make_algorithm
from learner.algo.ppo import PPOAlgorithm
from learner.algo.selector import Selected, select
from learner.contract.config import TrainConfig
from learner.contract.episode import Episode
from learner.contract.problem import build_problem
from learner.contract.runner import SceneRunner, collect

WALK_ENV = "tests.support.toy_env:WalkEnv"


def walk_algo(selector: dict | None = None, ppo: dict | None = None) -> PPOAlgorithm:
    """``policy_mapping: kind`` (one policy, nobody to borrow from), 16-wide networks."""
    cfg = TrainConfig.from_dict(
        {
            "env": WALK_ENV,
            "eval_episodes": 0,
            "policy_mapping": "kind",
            "selector": selector or {},
            "ppo": {"hidden": 16, **(ppo or {})},
        }
    )
    problem = build_problem(cfg)
    return make_algorithm(cfg, problem.specs, problem.mapping)


def walk_round(algo: PPOAlgorithm, steps: int = 400) -> tuple[list[Episode], str, list[Selected]]:
    """``steps`` env steps of episodes acted by ``algo``'s weights, and the policy id and
    trajectories the selector chose for it."""
    runner = SceneRunner(envs.make(WALK_ENV), algo.mapping, 0, 0, worker_id="scene-0")
    runner.set_weights(algo.actor_weights(), 0)
    episodes = collect([runner], steps)
    ((pid, items),) = select(episodes, algo.kinds, algo.selector_cfg)[0].items()
    return episodes, pid, items
