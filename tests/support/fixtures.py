"""Hand-made trajectories and episodes for the learner's unit tests."""

from __future__ import annotations

import numpy as np

from learner.contract.episode import AgentTrajectory, Episode


def traj(
    agent,
    pid,
    rewards,
    success=False,
    obs_dim=2,
    act_dim=None,
    obs=None,
    actions=None,
    terminated=True,
    version=0,
):
    """A trajectory with the given per-step rewards; success at the last step if asked."""
    T = len(rewards)
    r = np.asarray(rewards, np.float32)
    if obs is None:
        obs = np.arange(T * obs_dim, dtype=np.float32).reshape(T, obs_dim)
    if actions is None:
        actions = np.zeros((T, act_dim), np.float32) if act_dim else np.zeros(T, np.int64)
    K = act_dim or 1
    term = np.zeros(T, bool)
    trunc = np.zeros(T, bool)
    (term if terminated else trunc)[-1] = True
    succ = np.zeros(T, bool)
    succ[-1] = success
    return AgentTrajectory(
        agent=agent,
        policy_id=pid,
        version=version,
        obs=np.asarray(obs, np.float32),
        actions=actions,
        logp=np.full((T, K), np.log(0.5), np.float32),
        rewards=r,
        terminated=term,
        truncated=trunc,
        success=succ,
        last_obs=np.full(obs.shape[1], -1.0, np.float32),
    )


def episode(*trajs, scene_id=0):
    return Episode(scene_id=scene_id, worker_id="test", trajectories={t.agent: t for t in trajs})


def spread(total: float, steps: int) -> list[float]:
    """``steps`` rewards summing to ``total``, the last one carrying it."""
    return [0.0] * (steps - 1) + [float(total)]
