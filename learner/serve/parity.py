"""Does an exported policy act as the numpy actor does? The observations to compare on
(random ones and ones recorded from episodes the scripted players play) and the
comparison itself. No Ray and no gRPC: the tests and ``benchmarks/serve.py`` use it."""

from __future__ import annotations

from typing import Any

import numpy as np

import envs
from learner.contract.inference import ActorWeights, NumpyActor
from learner.serve.policies import PolicySet


def random_observations(dim: int, n: int = 10_000, seed: int = 1, scale: float = 2.0):
    """``n`` standard normal observations times ``scale`` (wider than most envs give)."""
    rng = np.random.default_rng(seed)
    return (rng.standard_normal((n, dim)) * scale).astype(np.float32)


def recorded_observations(
    env_name: str, agent: str, n: int = 1000, seed: int = 0, env_config: dict | None = None
) -> np.ndarray:
    """``n`` observations of ``agent`` from episodes that the env's scripted players play."""
    env = envs.make(env_name, **(env_config or {}))
    players = {a: envs.scripted(env_name, a) for a in env.possible_agents}
    rows: list[np.ndarray] = []
    episode = 0
    try:
        while len(rows) < n:
            for p in players.values():
                if hasattr(p, "reset"):
                    p.reset(seed=seed + episode)
            obs, _ = env.reset(seed=seed + episode)
            while env.agents and len(rows) < n:
                if agent in obs:
                    rows.append(obs[agent])
                obs, *_ = env.step({a: players[a](obs[a]) for a in env.agents})
            episode += 1
    finally:
        env.close()
    return np.asarray(rows, np.float32)


def compare(policies: PolicySet, pid: str, weights: ActorWeights, obs: np.ndarray) -> dict:
    """onnxruntime's deterministic actions (and ``dist``) against ``NumpyActor``'s.

    ``action_max_abs``: max |a_onnx - a_numpy| (for a Discrete policy, over the action
    indices: 0 when every action is the same); ``mismatches``: observations whose
    actions differ by more than 1e-5; ``raw_max_abs``: max abs error of the network's
    output (the mean or the logits)."""
    actor = NumpyActor(weights)
    expected, _ = actor.act(obs, np.random.default_rng(0), deterministic=True)
    action, dist = policies.run(pid, obs)
    raw = actor.forward(obs)
    diff = np.abs(action.astype(np.float64) - expected.astype(np.float64))
    per_obs = diff.reshape(len(obs), -1).max(axis=1)
    result: dict[str, Any] = {
        "observations": len(obs),
        "head": weights.head,
        "action_max_abs": float(diff.max()),
        "mismatches": int((per_obs > 1e-5).sum()),
        "raw_max_abs": float(np.abs(dist[:, : raw.shape[1]] - raw).max()),
    }
    return result
