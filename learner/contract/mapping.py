"""Which policy controls which agent, and what each policy's spaces are.

A policy controls every agent of one kind (``mode="kind"``), or of one kind and
team (``mode="team_kind"``: ``blue_striker`` and ``red_striker`` are two
policies of kind ``striker``), or each agent alone (``mode="agent"``). With a
population of ``n`` members per policy, scene ``s`` is played by member
``s % n`` (ids ``striker.0``, ``striker.1``, ...): several policies of one kind,
with different initial weights (SPEC section 1, "population").
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import gymnasium as gym
import numpy as np

MAPPING_MODES = ("kind", "team_kind", "agent")


@dataclass(frozen=True)
class PolicySpec:
    """What a policy's networks must fit."""

    policy_id: str
    kind: str
    obs_space: gym.spaces.Box
    action_space: gym.spaces.Space  # Box or Discrete
    critic_dim: int  # centralised critic input: sum of every agent's obs dim

    @cached_property  # read per trajectory at the door: computed once
    def obs_dim(self) -> int:
        return int(np.prod(self.obs_space.shape))

    @cached_property  # read per trajectory at the door: computed once
    def discrete(self) -> bool:
        return isinstance(self.action_space, gym.spaces.Discrete)

    @cached_property  # read per trajectory at the door: computed once
    def act_dim(self) -> int:
        """Network output size: number of actions (Discrete) or dimensions (Box)."""
        if self.discrete:
            return int(self.action_space.n)
        return int(np.prod(self.action_space.shape))

    @cached_property  # read per trajectory at the door: computed once
    def logp_dim(self) -> int:
        """K of the ``logp`` column: one per action dimension (Box), one (Discrete)."""
        return 1 if self.discrete else self.act_dim


def agent_team(env, agent: str) -> str:
    """The agent's team: ``env.agent_team`` if the env has it, else ``""`` (no teams)."""
    fn = getattr(env, "agent_team", None)
    return fn(agent) if fn is not None else ""


def agent_kind(env, agent: str) -> str:
    """The agent's kind: ``env.agent_kind`` if the env has it, else the agent's
    name without a trailing ``_<number>`` (PettingZoo's ``adversary_0`` -> ``adversary``)."""
    fn = getattr(env, "agent_kind", None)
    if fn is not None:
        return fn(agent)
    head, _, tail = agent.rpartition("_")
    return head if head and tail.isdigit() else agent


class PolicyMapping:
    """Maps (agent, scene) to a policy id, for one env's agent set."""

    def __init__(self, env, mode: str = "kind", population: int = 1):
        if mode not in MAPPING_MODES:
            raise ValueError(f"policy_mapping: unknown mode {mode!r}; known: {MAPPING_MODES}")
        if population < 1:
            raise ValueError(f"population: must be >= 1, got {population}")
        self.mode = mode
        self.population = population
        self.agents: list[str] = list(env.possible_agents)
        self.kinds = {a: agent_kind(env, a) for a in self.agents}
        teams = {a: agent_team(env, a) for a in self.agents}
        if mode == "kind":
            self._base = dict(self.kinds)
        elif mode == "team_kind":
            self._base = {a: f"{teams[a]}_{k}" if teams[a] else k for a, k in self.kinds.items()}
        else:
            self._base = {a: a for a in self.agents}
        for a in self.agents:
            self._check_spaces(env, a)

    def _check_spaces(self, env, agent: str) -> None:
        obs = env.observation_space(agent)
        act = env.action_space(agent)
        if not isinstance(obs, gym.spaces.Box) or len(obs.shape) != 1:
            raise ValueError(f"env: agent {agent!r} needs a flat Box observation, got {obs}")
        if not isinstance(act, gym.spaces.Box | gym.spaces.Discrete):
            raise ValueError(f"env: agent {agent!r} needs a Box or Discrete action, got {act}")
        for other in self.agents:
            if self._base[other] == self._base[agent] and other != agent:
                if env.observation_space(other) != obs or env.action_space(other) != act:
                    raise ValueError(
                        f"env: agents {agent!r} and {other!r} share policy "
                        f"{self._base[agent]!r} but their spaces differ"
                    )

    def policy_for(self, agent: str, scene_id: int = 0) -> str:
        base = self._base[agent]
        if self.population == 1:
            return base
        return f"{base}.{scene_id % self.population}"

    def policy_ids(self) -> list[str]:
        """Every policy id, in agent order then population member."""
        ids: list[str] = []
        for agent in self.agents:
            for member in range(self.population):
                pid = self.policy_for(agent, member)
                if pid not in ids:
                    ids.append(pid)
        return ids

    def specs(self, env) -> dict[str, PolicySpec]:
        critic_dim = sum(int(np.prod(env.observation_space(a).shape)) for a in self.agents)
        out: dict[str, PolicySpec] = {}
        for agent in self.agents:
            for member in range(self.population):
                pid = self.policy_for(agent, member)
                out.setdefault(
                    pid,
                    PolicySpec(
                        policy_id=pid,
                        kind=self.kinds[agent],
                        obs_space=env.observation_space(agent),
                        action_space=env.action_space(agent),
                        critic_dim=critic_dim,
                    ),
                )
        return out
