"""Plays one scene: steps a PettingZoo ``ParallelEnv`` with the current actors
and records each finished episode as an ``Episode``.

No Ray and no gRPC here; the serial trainer, the Ray scene worker and the
evaluator all drive this class. Inference is numpy (``NumpyActor``), one call
per policy per step, never a call to another process.

Seeding: episode ``k`` of scene ``s`` of a run with seed ``seed`` resets the env
with a seed drawn from ``SeedSequence([seed, s, k])`` and samples actions from a
generator of the same sequence, so any episode can be replayed from its three
numbers, and a resumed run continues the same stream.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from learner.contract.episode import AgentTrajectory, Episode
from learner.contract.inference import ActorWeights, NumpyActor
from learner.contract.mapping import PolicyMapping
from learner.contract.stats import SCRIPTED  # policy id recorded for agents a scripted player plays


def _logp_dim(space) -> int:
    """Columns of the logp record: one per Box dimension, one for Discrete."""
    shape = getattr(space, "shape", None)
    return int(np.prod(shape)) if shape else 1


def episode_seeds(seed: int, scene_id: int, episode_index: int) -> tuple[int, np.random.Generator]:
    """The env reset seed and the action-sampling generator of one episode."""
    ss = np.random.SeedSequence([seed, scene_id, episode_index])
    env_seed, act_seed = ss.generate_state(2)
    return int(env_seed), np.random.default_rng(int(act_seed))


class SceneRunner:
    """One scene: an env, the actors of its agents, and an episode counter."""

    def __init__(
        self,
        env,
        mapping: PolicyMapping,
        scene_id: int,
        seed: int,
        worker_id: str = "serial",
        deterministic: bool = False,
        scripted_opponents: float = 0.0,
        scripted_factory: Callable[[str], Callable] | None = None,
    ):
        self.env = env
        self.mapping = mapping
        self.scene_id = scene_id
        self.seed = seed
        self.worker_id = worker_id
        self.deterministic = deterministic
        self.episode_index = 0
        self.agents = list(env.possible_agents)
        self.policy_of = {a: mapping.policy_for(a, scene_id) for a in self.agents}
        self.actors: dict[str, NumpyActor] = {}
        self.version = -1
        if scripted_opponents > 0 and scripted_factory is None:
            raise ValueError("scripted_opponents needs a scripted_factory")
        self.scripted_opponents = scripted_opponents
        self._scripted_factory = scripted_factory
        self._scripted_players: dict[str, Callable] = {}

    def _draw_opponent(self, rng: np.random.Generator) -> dict[str, Callable]:
        """With probability ``scripted_opponents``, one agent (uniform) is scripted."""
        if self.scripted_opponents <= 0 or rng.random() >= self.scripted_opponents:
            return {}
        agent = self.agents[int(rng.integers(len(self.agents)))]
        if agent not in self._scripted_players:
            self._scripted_players[agent] = self._scripted_factory(agent)
        return {agent: self._scripted_players[agent]}

    def set_weights(self, weights: dict[str, ActorWeights], version: int) -> None:
        """Use these actors from the next episode on."""
        needed = set(self.policy_of.values())
        self.actors = {pid: NumpyActor(w) for pid, w in weights.items() if pid in needed}
        self.version = version

    def run_episode(self, scripted: dict[str, Callable] | None = None) -> Episode:
        """Play one whole episode. Agents in ``scripted`` act through those callables
        (``policy(obs) -> action``) and are recorded with policy id ``"scripted"``;
        without ``scripted``, the opponent pool (``scripted_opponents``) may draw one."""
        env_seed, rng = episode_seeds(self.seed, self.scene_id, self.episode_index)
        self.episode_index += 1
        if scripted is None:
            scripted = self._draw_opponent(rng)
        for policy in scripted.values():
            if hasattr(policy, "reset"):
                policy.reset(seed=env_seed)
        obs, _ = self.env.reset(seed=env_seed)
        groups: dict[str, list[str]] = {}
        for agent in self.agents:
            if agent not in scripted:
                groups.setdefault(self.policy_of[agent], []).append(agent)
        plan = [(self.actors[pid], members) for pid, members in groups.items()]
        zero_logp = {a: np.zeros(_logp_dim(self.env.action_space(a)), np.float32) for a in scripted}
        deterministic = self.deterministic
        # per agent, one tuple per step: obs, action, logp, reward, terminated, truncated, success
        rec: dict[str, list[tuple]] = {a: [] for a in self.agents}
        last_obs: dict[str, np.ndarray] = {}
        outcome: dict[str, str] = {}
        env = self.env
        while env.agents:
            live = env.agents
            actions: dict = {}
            logps: dict = {}
            for actor, members in plan:
                if len(members) == 1:
                    agent = members[0]
                    if agent in obs:
                        act, logp = actor.act(obs[agent][None], rng, deterministic)
                        actions[agent], logps[agent] = act[0], logp[0]
                    continue
                present = [a for a in members if a in obs]
                if present:
                    act, logp = actor.act(np.stack([obs[a] for a in present]), rng, deterministic)
                    for i, agent in enumerate(present):
                        actions[agent], logps[agent] = act[i], logp[i]
            for agent, policy in scripted.items():
                if agent in obs:
                    actions[agent] = policy(obs[agent])
                    logps[agent] = zero_logp[agent]
            next_obs, rewards, terms, truncs, infos = env.step(actions)
            for agent in live:
                info = infos.get(agent)
                term, trunc = terms[agent], truncs[agent]
                rec[agent].append(
                    (
                        obs[agent],
                        actions[agent],
                        logps[agent],
                        rewards[agent],
                        term,
                        trunc,
                        bool(info.get("success", False)) if info else False,
                    )
                )
                if term or trunc:
                    last_obs[agent] = next_obs[agent]
                    outcome[agent] = str(info.get("outcome", "")) if info else ""
            obs = next_obs
        trajectories = {}
        for agent in self.agents:
            o, a, lp, r, te, tr, su = zip(*rec[agent], strict=True) if rec[agent] else ((),) * 7
            T = len(r)
            trajectories[agent] = AgentTrajectory(
                agent=agent,
                policy_id=SCRIPTED if agent in scripted else self.policy_of[agent],
                version=self.version,
                obs=np.asarray(o, np.float32),
                actions=np.asarray(a),
                logp=np.asarray(lp, np.float32).reshape(T, -1),
                rewards=np.asarray(r, np.float32),
                terminated=np.asarray(te, bool),
                truncated=np.asarray(tr, bool),
                success=np.asarray(su, bool),
                last_obs=np.asarray(last_obs[agent] if agent in last_obs else o[-1], np.float32),
            )
        return Episode(self.scene_id, self.worker_id, trajectories, outcome)


def collect(runners: list[SceneRunner], min_steps: int) -> list[Episode]:
    """Complete episodes from ``runners`` in turn until they hold at least ``min_steps`` env
    steps and every runner has played one: a round of the serial trainer."""
    episodes: list[Episode] = []
    steps = i = 0
    while steps < min_steps or i < len(runners):
        episodes.append(runners[i % len(runners)].run_episode())
        steps += episodes[-1].num_steps
        i += 1
    return episodes
