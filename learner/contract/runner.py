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

import math
from collections.abc import Callable, Mapping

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
        scripted_opponents: float | Mapping[str, float] = 0.0,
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
        if isinstance(scripted_opponents, Mapping):
            unknown = sorted(set(scripted_opponents) - set(self.agents))
            if unknown:
                raise ValueError(f"scripted_opponents: no agent {unknown} in {self.agents}")
            scripted_opponents = dict(scripted_opponents)
            share = math.fsum(scripted_opponents.values())
        else:
            share = scripted_opponents
        if share > 0 and scripted_factory is None:
            raise ValueError("scripted_opponents needs a scripted_factory")
        self.scripted_opponents = scripted_opponents
        self._scripted_factory = scripted_factory
        self._scripted_players: dict[str, Callable] = {}
        self._frozen_actors: dict[str, NumpyActor] = {}  # league snapshots in use

    def _draw_opponent(self, rng: np.random.Generator) -> dict[str, Callable]:
        """With probability ``scripted_opponents``, one agent (uniform) is scripted; given
        per agent, agent ``a`` with probability ``scripted_opponents[a]``."""
        share = self.scripted_opponents
        if isinstance(share, dict):
            if not share:
                return {}
            u = rng.random()
            agent = None
            for candidate in self.agents:  # the env's order
                u -= share.get(candidate, 0.0)
                if u < 0:
                    agent = candidate
                    break
            if agent is None:
                return {}
        else:
            if share <= 0 or rng.random() >= share:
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

    def run_episode(
        self,
        scripted: dict[str, Callable] | None = None,
        frozen: dict[str, tuple[str, ActorWeights]] | None = None,
    ) -> Episode:
        """Play one whole episode. Agents in ``scripted`` act through those callables
        (``policy(obs) -> action``) and are recorded with policy id ``"scripted"``; agents
        in ``frozen`` act with those weights and are recorded with the given player id
        (a league snapshot such as ``"defender@v40"``), their log-probs kept. Without
        either, the opponent pool (``scripted_opponents``) may draw a scripted agent."""
        env_seed, rng = episode_seeds(self.seed, self.scene_id, self.episode_index)
        self.episode_index += 1
        if scripted is None and frozen is None:
            scripted = self._draw_opponent(rng)
        scripted, frozen = scripted or {}, frozen or {}
        for policy in scripted.values():
            if hasattr(policy, "reset"):
                policy.reset(seed=env_seed)
        obs, _ = self.env.reset(seed=env_seed)
        recorded_as = {
            a: SCRIPTED if a in scripted else frozen[a][0] if a in frozen else self.policy_of[a]
            for a in self.agents
        }
        plan = self._plan(scripted, frozen, recorded_as)
        zero_logp = {a: np.zeros(_logp_dim(self.env.action_space(a)), np.float32) for a in scripted}
        # per agent, one tuple per step: obs, action, logp, reward, terminated, truncated, success
        rec: dict[str, list[tuple]] = {a: [] for a in self.agents}
        last_obs: dict[str, np.ndarray] = {}
        outcome: dict[str, str] = {}
        env = self.env
        while env.agents:
            live = env.agents
            actions, logps = self._act(plan, obs, rng)
            for agent, policy in scripted.items():
                if agent in obs:
                    actions[agent] = policy(obs[agent])
                    logps[agent] = zero_logp[agent]
            next_obs, rewards, terms, truncs, infos = env.step(actions)
            for agent in live:
                info = infos.get(agent)
                term, trunc = terms[agent], truncs[agent]
                success = bool(info.get("success", False)) if info else False
                step = (obs[agent], actions[agent], logps[agent], rewards[agent], term, trunc)
                rec[agent].append((*step, success))
                if term or trunc:
                    last_obs[agent] = next_obs[agent]
                    outcome[agent] = str(info.get("outcome", "")) if info else ""
            obs = next_obs
        trajectories = {
            a: self._trajectory(a, recorded_as[a], rec[a], last_obs) for a in self.agents
        }
        return Episode(self.scene_id, self.worker_id, trajectories, outcome)

    def _plan(self, scripted, frozen, recorded_as) -> list[tuple[NumpyActor, list[str]]]:
        """The actors of the episode and the agents each acts for (one call per step)."""
        groups: dict[str, list[str]] = {}
        for agent in self.agents:
            if agent not in scripted:
                groups.setdefault(recorded_as[agent], []).append(agent)
        plan = []
        for pid, members in groups.items():
            if pid in self.actors:
                actor = self.actors[pid]
            else:  # a frozen player: its actor built once, kept while it is in use
                if pid not in self._frozen_actors:
                    self._frozen_actors[pid] = NumpyActor(frozen[members[0]][1])
                actor = self._frozen_actors[pid]
            plan.append((actor, members))
        in_use = {pid for pid, _ in frozen.values()}
        for pid in list(self._frozen_actors):
            if pid not in in_use:
                del self._frozen_actors[pid]
        return plan

    def _act(self, plan, obs, rng) -> tuple[dict, dict]:
        """Actions and log-probs of the agents the actors play, one call per actor."""
        actions: dict = {}
        logps: dict = {}
        for actor, members in plan:
            if len(members) == 1:
                agent = members[0]
                if agent in obs:
                    act, logp = actor.act(obs[agent][None], rng, self.deterministic)
                    actions[agent], logps[agent] = act[0], logp[0]
                continue
            present = [a for a in members if a in obs]
            if present:
                act, logp = actor.act(np.stack([obs[a] for a in present]), rng, self.deterministic)
                for i, agent in enumerate(present):
                    actions[agent], logps[agent] = act[i], logp[i]
        return actions, logps

    def _trajectory(self, agent, policy_id, steps, last_obs) -> AgentTrajectory:
        o, a, lp, r, te, tr, su = zip(*steps, strict=True) if steps else ((),) * 7
        T = len(r)
        return AgentTrajectory(
            agent=agent,
            policy_id=policy_id,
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


def collect(
    runners: list[SceneRunner],
    min_steps: int,
    play: Callable[[SceneRunner], Episode] | None = None,
) -> list[Episode]:
    """Complete episodes from ``runners`` in turn until they hold at least ``min_steps`` env
    steps and every runner has played one: a round of the serial trainer. ``play(runner)``
    plays one episode (default: ``runner.run_episode()``)."""
    play = play or SceneRunner.run_episode
    episodes: list[Episode] = []
    steps = i = 0
    while steps < min_steps or i < len(runners):
        episodes.append(play(runners[i % len(runners)]))
        steps += episodes[-1].num_steps
        i += 1
    return episodes
