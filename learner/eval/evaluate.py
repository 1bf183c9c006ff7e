"""Success rates against the scripted opponents, the end-of-run evaluation.

For each agent of the scene: that agent plays with the learned actor (its mean
action, or its most likely discrete action), every other agent is the env's
scripted player (``learner.eval.matchup.play``). The same seeded start states are used
for every policy that is compared (common random numbers), so two rates differ by
the policy alone. An env without scripted players (``gym:<id>``, user factories)
is evaluated with every agent learned, in one match.
"""

from __future__ import annotations

from typing import Any

from learner.contract.inference import ActorWeights
from learner.contract.mapping import PolicyMapping
from learner.contract.problem import has_scripted
from learner.eval.matchup import Side, play


def evaluate(
    env_name: str,
    env_config: dict[str, Any],
    mapping: PolicyMapping,
    weights: dict[str, ActorWeights] | None,
    episodes: int,
    seed: int,
    learned_agents: list[str] | None = None,
) -> dict[str, dict[str, Any]]:
    """Per agent: ``success_rate``, ``ci95``, ``successes``, ``episodes``, ``return_mean``
    and ``outcomes``, with that agent learned (``weights``) or, with ``weights=None``,
    scripted, and all the other agents scripted."""
    agents = list(mapping.agents)
    scripted = Side("scripted")
    learned = Side("trained", mapping=mapping, weights=weights) if weights is not None else None
    if not has_scripted(env_name, agents):
        if learned is None:
            return {}
        tallies = play(env_name, env_config, {a: learned for a in agents}, episodes, seed)
        return {a: tallies[a].summary() for a in learned_agents or agents}
    results: dict[str, dict[str, Any]] = {}
    for agent in learned_agents or agents:
        sides = {a: scripted for a in agents}
        sides[agent] = learned or scripted
        results[agent] = play(env_name, env_config, sides, episodes, seed)[agent].summary()
    return results
