"""Success rates against the scripted opponents.

For each agent of the scene: that agent plays with the learned actor (its mean
action, or its most likely discrete action), every other agent is the env's
scripted player. The same seeded start states are used for every policy that is
compared (common random numbers), so two rates differ by the policy alone.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import envs
from learner.inference import ActorWeights
from learner.mapping import PolicyMapping
from scene_workers.runner import SceneRunner

EVAL_SEED_OFFSET = 1_000_003  # eval episodes never reuse a training episode's seed


def has_scripted(env_name: str, agents: list[str]) -> bool:
    if ":" in env_name:  # gym:<id> and user factories have no scripted players
        return False
    try:
        for agent in agents:
            envs.scripted(env_name, agent)
    except (ValueError, KeyError, NotImplementedError):
        return False
    return True


def evaluate(
    env_name: str,
    env_config: dict[str, Any],
    mapping: PolicyMapping,
    weights: dict[str, ActorWeights] | None,
    episodes: int,
    seed: int,
    learned_agents: list[str] | None = None,
) -> dict[str, dict[str, Any]]:
    """Per agent: ``success_rate``, ``successes``, ``episodes``, ``return_mean`` and
    ``outcomes``, with that agent learned (``weights``) or, with ``weights=None``,
    scripted, and all the other agents scripted."""
    env = envs.make(env_name, **env_config)
    agents = list(env.possible_agents)
    scripted_ok = has_scripted(env_name, agents)
    results: dict[str, dict[str, Any]] = {}
    if weights is None and not scripted_ok:
        env.close()
        return results
    try:
        for agent in learned_agents or agents:
            runner = SceneRunner(
                env,
                mapping,
                scene_id=0,
                seed=seed + EVAL_SEED_OFFSET,
                worker_id="eval",
                deterministic=True,
            )
            if weights is not None:
                runner.set_weights(weights, version=-1)
            wins, total_return = 0, 0.0
            outcomes: Counter = Counter()
            for _ in range(episodes):
                others = (
                    {a: envs.scripted(env_name, a) for a in agents if a != agent}
                    if scripted_ok
                    else {}
                )
                if weights is None:
                    others[agent] = envs.scripted(env_name, agent)
                ep = runner.run_episode(scripted=others)
                traj = ep.trajectories[agent]
                wins += traj.succeeded
                total_return += traj.episode_return
                outcomes[ep.outcome.get(agent, "")] += 1
            results[agent] = {
                "success_rate": wins / max(episodes, 1),
                "successes": wins,
                "episodes": episodes,
                "return_mean": total_return / max(episodes, 1),
                "outcomes": dict(outcomes),
            }
    finally:
        env.close()
    return results
