"""One finished episode of one scene: a trajectory per agent, as plain arrays.

The scene runner records it, the wire format carries it column by column
(``learner.contract.columns`` names), the selector and the loss read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from learner.contract import columns as C


@dataclass
class AgentTrajectory:
    """The steps one agent took in one episode, acting with one weights version."""

    agent: str
    policy_id: str
    version: int  # weights version of the policy that acted
    obs: np.ndarray  # [T, obs_dim] float32
    actions: np.ndarray  # [T, act_dim] float32 or [T] int64
    logp: np.ndarray  # [T, K] float32
    rewards: np.ndarray  # [T] float32
    terminated: np.ndarray  # [T] bool
    truncated: np.ndarray  # [T] bool
    success: np.ndarray  # [T] bool
    last_obs: np.ndarray  # [obs_dim] float32

    def __len__(self) -> int:
        return int(self.rewards.shape[0])

    @property
    def episode_return(self) -> float:
        return float(self.rewards.sum(dtype=np.float64))

    @property
    def succeeded(self) -> bool:
        """The agent achieved its goal: ``info["success"]`` at its last step."""
        return bool(len(self) > 0 and self.success[-1])

    @property
    def bootstrap(self) -> bool:
        """The episode was cut (truncated), not ended: the last value must be bootstrapped."""
        return bool(len(self) > 0 and not self.terminated[-1])

    def column(self, name: str) -> np.ndarray:
        return getattr(self, name)


@dataclass
class Episode:
    """All agents' trajectories of one episode of one scene, in the env's agent order."""

    scene_id: int
    worker_id: str
    trajectories: dict[str, AgentTrajectory]  # agent -> trajectory, env.possible_agents order
    outcome: dict[str, str] = field(default_factory=dict)  # agent -> info["outcome"]

    @property
    def num_steps(self) -> int:
        """Env steps: the longest agent trajectory."""
        return max((len(t) for t in self.trajectories.values()), default=0)

    @property
    def agents(self) -> list[str]:
        return list(self.trajectories)


def critic_order(agents: list[str], agent: str) -> list[str]:
    """The fixed order in which ``agent``'s critic sees the scene: itself first,
    then the other agents in the env's order, starting after itself.

    >>> critic_order(["a", "b", "c", "d"], "c")
    ['c', 'd', 'a', 'b']
    """
    i = agents.index(agent)
    return agents[i:] + agents[:i]


def _obs_rows(traj: AgentTrajectory, rows: int) -> np.ndarray:
    """``rows`` observation rows of one agent: obs[t] while it acts, last_obs at
    t = T, zeros after it has left the episode."""
    out = np.zeros((rows, traj.obs.shape[1]), dtype=np.float32)
    n = min(len(traj), rows)
    out[:n] = traj.obs[:n]
    if len(traj) < rows:
        out[len(traj)] = traj.last_obs
    return out


def critic_obs(episode: Episode, agent: str) -> np.ndarray:
    """The centralised critic's input for ``agent``: ``[T + 1, sum of obs dims]``.

    Row t is the agent's own observation at step t followed by every other
    agent's observation at the same step, in ``critic_order``; an agent that has
    already left the episode contributes zeros. Row T is the state after the last
    step (for the bootstrap value of a truncated trajectory).
    """
    agents = episode.agents
    rows = len(episode.trajectories[agent]) + 1
    parts = [_obs_rows(episode.trajectories[a], rows) for a in critic_order(agents, agent)]
    return np.concatenate(parts, axis=1)


def local_obs(episode: Episode, agent: str) -> np.ndarray:
    """The local critic's input (the PPO baseline): own obs rows then last_obs."""
    traj = episode.trajectories[agent]
    return _obs_rows(traj, len(traj) + 1)


__all__ = ["AgentTrajectory", "Episode", "critic_order", "critic_obs", "local_obs", "C"]
