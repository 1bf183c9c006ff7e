"""Any gymnasium environment as a one-agent PettingZoo scene.

The agent is ``agent`` of kind ``agent``; ``infos["agent"]["success"]`` is the
wrapped env's own ``info["success"]`` (or ``info["is_success"]``) when it
reports one, else False. Used to check the PPO core on standard tasks
(``mpo train --serial --env gym:CartPole-v1``).

An env id gymnasium does not know, or one whose code needs a package that is not
installed (gymnasium's Box2D envs without ``box2d``, say), is a ``ValueError`` with one
line naming the id and the package (``check_id``, run when a config is checked).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv

AGENT = "agent"


def _missing(env_id: str, err: ImportError) -> ValueError:
    name = (err.name or str(err)).split(".")[0]
    return ValueError(
        f"env: gymnasium env {env_id!r} needs the Python package {name!r}, which is not "
        f"installed (pip install {name}, or the gymnasium extra that has it)"
    )


def check_id(env_id: str) -> None:
    """Raise ``ValueError`` (one line) unless gymnasium knows ``env_id`` and can import its
    code, without building the env."""
    try:
        spec = gym.spec(env_id)
        if isinstance(spec.entry_point, str):
            gym.envs.registration.load_env_creator(spec.entry_point)
    except gym.error.Error as err:
        raise ValueError(f"env: cannot make gymnasium env {env_id!r}: {err}") from None
    except ImportError as err:
        raise _missing(env_id, err) from None


class GymScene(ParallelEnv):
    metadata = {"name": "gym_scene", "render_modes": ["rgb_array"]}

    def __init__(self, env_id: str, render_mode: str | None = None, **kwargs: Any):
        try:
            self._env = gym.make(env_id, render_mode=render_mode, **kwargs)
        except gym.error.Error as err:
            raise ValueError(f"env: cannot make gymnasium env {env_id!r}: {err}") from None
        except ImportError as err:
            raise _missing(env_id, err) from None
        obs_space = self._env.observation_space
        if not isinstance(obs_space, gym.spaces.Box):
            raise ValueError(f"env: {env_id!r} needs a Box observation space, got {obs_space}")
        self._obs_space = gym.spaces.Box(
            obs_space.low.reshape(-1).astype(np.float32),
            obs_space.high.reshape(-1).astype(np.float32),
            dtype=np.float32,
        )
        self.render_mode = render_mode
        self.possible_agents = [AGENT]
        self.agents: list[str] = []

    def observation_space(self, agent: str) -> gym.spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> gym.spaces.Space:
        return self._env.action_space

    def agent_kind(self, agent: str) -> str:
        return AGENT

    def agent_team(self, agent: str) -> str:
        return ""

    def _obs(self, obs) -> dict[str, np.ndarray]:
        return {AGENT: np.asarray(obs, np.float32).reshape(-1)}

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, info = self._env.reset(seed=seed, options=options)
        self.agents = [AGENT]
        return self._obs(obs), {AGENT: info}

    def step(self, actions: dict):
        if set(actions) != {AGENT}:
            raise ValueError(f"actions: expected exactly agent {AGENT!r}, got {sorted(actions)}")
        action = actions[AGENT]
        space = self._env.action_space
        if isinstance(space, gym.spaces.Box):
            action = np.asarray(action, dtype=np.float32).reshape(space.shape)
            if not np.all(np.isfinite(action)):
                raise ValueError(f"agent {AGENT!r}: action is not finite: {action}")
            action = np.clip(action, space.low, space.high)
        obs, reward, terminated, truncated, info = self._env.step(action)
        info = dict(info)
        if terminated or truncated:
            info["success"] = bool(info.get("success", info.get("is_success", False)))
            info.setdefault("outcome", "terminated" if terminated else "timeout")
            self.agents = []
        return (
            self._obs(obs),
            {AGENT: float(reward)},
            {AGENT: bool(terminated)},
            {AGENT: bool(truncated)},
            {AGENT: info},
        )

    def render(self):
        return self._env.render()

    def close(self):
        self._env.close()
