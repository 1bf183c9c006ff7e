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
from learner.eval.curves import success_seen
from learner.eval.matchup import Side, goal_difference, play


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


def any_success(*evaluations: dict[str, dict[str, Any]] | None) -> bool:
    """Whether an episode of any of these evaluations (``evaluate``'s results, or None)
    succeeded."""
    return any(r.get("successes", 0) > 0 for e in evaluations if e for r in e.values())


def reports_success(
    env_name: str,
    agents: list[str],
    rows: list[dict[str, Any]],
    *evaluations: dict[str, dict[str, Any]] | None,
) -> bool:
    """Whether the env reports success. An env of ours, with its scripted players (usv,
    soccer), does. Another (``gym:<id>``, a factory) is known by its episodes: it does if
    one succeeded, in training (the run's metrics ``rows``) or in ``evaluations``. A
    gymnasium env without ``info["success"]`` (``gym:InvertedPendulum-v5``) never shows
    one: ``envs.gym_scene`` reports False, so its success rates are 0 by default, not by
    play."""
    if has_scripted(env_name, agents):
        return True
    return success_seen(rows) or any_success(*evaluations)


def teams(env_name: str, env_config: dict[str, Any], agents: list[str]) -> dict[str, list[str]]:
    """The env's teams of two or more agents, ``{team: [agents]}`` (``{}`` for an env
    without teams, or whose teams are single agents, like the USV duel)."""
    import envs

    env = envs.make(env_name, **env_config)
    try:
        team_of = getattr(env, "agent_team", None)
        out: dict[str, list[str]] = {}
        for a in agents:
            team = team_of(a) if team_of is not None else ""
            if team:
                out.setdefault(team, []).append(a)
        return {t: members for t, members in out.items() if len(members) > 1}
    finally:
        env.close()


def evaluate_teams(
    env_name: str,
    env_config: dict[str, Any],
    mapping: PolicyMapping,
    weights: dict[str, ActorWeights] | None,
    episodes: int,
    seed: int,
) -> dict[str, dict[str, Any]]:
    """Per team (``teams``; an env with scripted players): the whole team learned
    (``weights``; ``None``: scripted) against the scripted others, on the same seeded
    start states as ``evaluate``. Each entry: ``goal_difference`` (the team's first
    agent's ``scored`` minus ``conceded`` outcomes per episode, with its 95 % interval,
    ``learner.eval.matchup.goal_difference``) and ``agents``, each member's summary."""
    agents = list(mapping.agents)
    if not has_scripted(env_name, agents):
        return {}
    scripted = Side("scripted")
    learned = Side("trained", mapping=mapping, weights=weights) if weights is not None else None
    results: dict[str, dict[str, Any]] = {}
    for team, members in teams(env_name, env_config, agents).items():
        sides = {a: scripted for a in agents}
        for a in members:
            sides[a] = learned or scripted
        tallies = play(env_name, env_config, sides, episodes, seed)
        first = tallies[members[0]]
        results[team] = {
            "goal_difference": goal_difference(
                first.outcomes.get("scored", 0), first.outcomes.get("conceded", 0), first.episodes
            ),
            "agents": {a: tallies[a].summary() for a in members},
        }
    return results
