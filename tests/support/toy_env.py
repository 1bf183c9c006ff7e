"""A tiny two-agent scene for learning tests: ``walker_0`` and ``walker_1`` (kind
``walker``) each start at 0 on a line and must reach their own target, +3 or -3,
shown to them as the sign in their observation. Actions: 0 left, 1 stay,
2 right. An agent succeeds when it reaches its target within ``max_steps``;
reward -0.05 per step, +1 on success. A random walker succeeds rarely."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv


class PlainWalkEnv(ParallelEnv):
    """The walk as a plain PettingZoo env: no ``agent_kind``/``agent_team``, agents named
    the way PettingZoo's MPE names them (``adversary_0``, ``adversary_1``, ``agent_0``), so
    their kinds come from the names (``learner.contract.mapping.agent_kind``)."""

    metadata = {"name": "plain_walk_v0"}
    AGENTS = ("adversary_0", "adversary_1", "agent_0")

    def __init__(self, max_steps: int = 8, goal: int = 3):
        self.possible_agents = list(self.AGENTS)
        self.agents: list[str] = []
        self.max_steps = max_steps
        self.goal = goal
        self._obs_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self._act_space = gym.spaces.Discrete(3)
        self.rng = np.random.default_rng()

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    def _obs(self, agent):
        return np.array(
            [self.pos[agent] / self.goal, self.target[agent], self.t / self.max_steps], np.float32
        )

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self.t = 0
        self.pos = {a: 0 for a in self.agents}
        self.target = {a: float(self.rng.choice([-1.0, 1.0])) for a in self.agents}
        return {a: self._obs(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        self.t += 1
        rewards, terms, truncs, infos = {}, {}, {}, {}
        for agent in self.agents:
            self.pos[agent] += int(actions[agent]) - 1
            won = self.pos[agent] == int(self.target[agent] * self.goal)
            rewards[agent] = -0.05 + (1.0 if won else 0.0)
            terms[agent] = won
            truncs[agent] = (not won) and self.t >= self.max_steps
            infos[agent] = {"reward_terms": {"step": -0.05, "goal": float(won)}}
            if won or truncs[agent]:
                infos[agent].update(success=won, outcome="reached" if won else "timeout")
        obs = {a: self._obs(a) for a in self.agents}
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos


class WalkEnv(PlainWalkEnv):
    """The walk of two walkers of kind ``walker``, with the env's own kind and team."""

    metadata = {"name": "walk_v0"}
    AGENTS = ("walker_0", "walker_1")

    def agent_kind(self, agent):
        return "walker"

    def agent_team(self, agent):
        return ""
