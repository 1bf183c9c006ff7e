"""MADDPG's data: an agent's steps of an episode as joint transitions (every agent's
observation and action, in the critic's order) and the replay buffer that keeps them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from learner.contract import columns as C
from learner.contract.episode import Episode, critic_obs, critic_order
from learner.contract.mapping import PolicyMapping, PolicySpec


@dataclass
class JointTransitions:
    """One agent's T steps of one episode, as its centralised critic sees them."""

    obs: np.ndarray  # [T + 1, critic_dim]: critic_obs rows; row t + 1 is step t's next obs
    actions: np.ndarray  # [T, act_total]: every agent's action at t, critic order, one-hot
    rewards: np.ndarray  # [T] float32: the agent's reward
    terminated: np.ndarray  # [T] bool: the agent's terminated flag (truncation bootstraps)
    next_alive: np.ndarray  # [T, n_agents] bool: slot still acts at t + 1 (own slot: always)
    slot_policies: list[str]  # the policy of each slot (agent) of the scene, critic order

    def __len__(self) -> int:
        return int(self.rewards.shape[0])


def joint_transitions(
    episode: Episode, agent: str, mapping: PolicyMapping, specs: dict[str, PolicySpec]
) -> JointTransitions:
    """``agent``'s joint transitions in ``episode``: the critic-ordered obs of all
    agents at t and t + 1, all actions at t (zeros for an agent already gone),
    the agent's reward and terminated flag, and each slot's policy id."""
    traj = episode.trajectories[agent]
    steps = len(traj)
    order = critic_order(episode.agents, agent)
    slot_policies = [mapping.policy_for(a, episode.scene_id) for a in order]
    actions, alive = [], []
    for other, pid in zip(order, slot_policies, strict=True):
        spec, tj = specs[pid], episode.trajectories[other]
        n = min(steps, len(tj))
        part = np.zeros((steps, spec.act_dim), np.float32)
        if spec.discrete:
            part[np.arange(n), np.asarray(tj.actions).reshape(-1)[:n].astype(np.int64)] = 1.0
        else:
            part[:n] = np.asarray(tj.actions, np.float32)[:n].reshape(n, spec.act_dim)
        actions.append(part)
        alive.append(np.arange(1, steps + 1) < len(tj))
    alive[0][:] = True
    return JointTransitions(
        obs=critic_obs(episode, agent),
        actions=np.concatenate(actions, axis=1),
        rewards=np.asarray(traj.rewards, np.float32),
        terminated=np.asarray(traj.terminated, bool),
        next_alive=np.stack(alive, axis=1),
        slot_policies=slot_policies,
    )


class ReplayBuffer:
    """A numpy ring buffer of one policy's joint transitions.

    Rows hold critic observations; a trajectory of T steps takes T + 1 rows, and
    the transition at row k has its next observation at row k + 1 (mod capacity),
    so each observation is stored once. The trajectory's last row (its final
    observation) is not a transition itself (``valid`` False). Writes go in ring
    order, so the row before the write position is always such a last row and no
    stored transition loses its successor.
    """

    FIELDS = ("obs", "actions", "rewards", "terminated", "valid", "next_alive", "slot_policy")

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, slots: int):
        self.capacity = capacity
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.actions = np.zeros((capacity, act_dim), np.float32)
        self.rewards = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.valid = np.zeros(capacity, bool)
        self.next_alive = np.zeros((capacity, slots), bool)
        self.slot_policy = np.zeros((capacity, slots), np.int32)
        self.pos = 0  # next row to write
        self.filled = 0  # rows written, at most capacity
        self._valid_idx: np.ndarray | None = None

    def __len__(self) -> int:
        """Stored transitions (valid rows)."""
        return int(self.valid[: self.filled].sum())

    def add(self, tr: JointTransitions, slot_policy: np.ndarray) -> None:
        steps = len(tr)
        rows = {
            C.OBS: tr.obs,
            C.ACTIONS: np.concatenate([tr.actions, np.zeros_like(tr.actions[:1])]),
            C.REWARDS: np.append(tr.rewards, 0.0),
            C.TERMINATED: np.append(tr.terminated.astype(np.float32), 1.0),
            "valid": np.append(np.ones(steps, bool), False),
            "next_alive": np.concatenate([tr.next_alive, np.zeros_like(tr.next_alive[:1])]),
            "slot_policy": np.repeat(slot_policy[None], steps + 1, axis=0),
        }
        n = min(steps + 1, self.capacity)  # a trajectory longer than the buffer: keep its end
        idx = (self.pos + np.arange(n)) % self.capacity
        for name, value in rows.items():
            getattr(self, name)[idx] = value[-n:]
        self.pos = int((self.pos + n) % self.capacity)
        self.filled = min(self.filled + n, self.capacity)
        self._valid_idx = None

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """``batch_size`` transitions drawn uniformly with replacement."""
        if self._valid_idx is None:
            self._valid_idx = np.flatnonzero(self.valid[: self.filled])
        i = self._valid_idx[rng.integers(len(self._valid_idx), size=batch_size)]
        j = (i + 1) % self.capacity
        return {
            C.OBS: self.obs[i],
            "next_obs": self.obs[j],
            C.ACTIONS: self.actions[i],
            C.REWARDS: self.rewards[i],
            C.TERMINATED: self.terminated[i],
            "next_alive": self.next_alive[i],
            "slot_policy": self.slot_policy[i],
        }

    def state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = {k: getattr(self, k)[: self.filled].copy() for k in self.FIELDS}
        state.update(pos=self.pos, filled=self.filled)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.filled, self.pos = int(state["filled"]), int(state["pos"])
        for name in self.FIELDS:
            array = getattr(self, name)
            array[:] = 0
            array[: self.filled] = state[name]
        self._valid_idx = None
