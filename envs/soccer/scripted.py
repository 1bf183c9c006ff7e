"""Scripted soccer players that see only the 112-float ray observation.

- ``ScriptedStriker`` turns until the ball is on its straight-ahead ray and runs at it,
  so it kicks the ball the way it faces. Close to the ball it lines up: if its own goal
  is ahead it strafes round the ball, and if the opponent goal is in view beside the
  ball it strafes so that ball and goal line up. It scans towards the side where it
  last saw the ball.
- ``ScriptedGoalie`` (it cannot turn; it faces the pitch) reads its lateral position
  from the side walls (the rays at 90 degrees either side), estimates where the ball
  is, and steps left/right onto the line from its goal's centre to the ball. When the
  ball comes close in front it steps out and clears it, then walks back as far as it
  stepped out (it counts its steps).

Both hold a little memory (where the ball was last seen), cleared by ``reset``;
``epsilon`` mixes in random actions from a generator seeded by ``reset(seed)``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from envs.soccer.env import AGENTS, BALL_RADIUS, GOAL_HALF_WIDTH, agent_kind
from envs.soccer.rays import (
    BALL,
    DISTANCE,
    FORWARD_RAY,
    N_ANGLES,
    N_HEIGHTS,
    OBS_SIZE,
    OPPONENT_GOAL,
    OWN_GOAL,
    RAY_OFFSETS,
    RAY_WIDTH,
    WALL,
)

# Actions (see env.py).
G_NOOP, G_FORWARD, G_BACK, G_RIGHT, G_LEFT = range(5)
S_NOOP, S_FORWARD, S_BACK, S_TURN_LEFT, S_TURN_RIGHT, S_LEFT, S_RIGHT = range(7)

RIGHT_RAY = int(np.argmin(RAY_OFFSETS))  # -90 degrees
LEFT_RAY = int(np.argmax(RAY_OFFSETS))  # +90 degrees
PITCH_HALF_WIDTH = 10.0


def _rays(obs: Any) -> np.ndarray:
    o = np.asarray(obs, dtype=np.float64).reshape(-1)
    if o.shape != (OBS_SIZE,):
        raise ValueError(f"scripted soccer: observation must have {OBS_SIZE} values, got {o.size}")
    return o.reshape(N_HEIGHTS, N_ANGLES, RAY_WIDTH)


def _nearest(rays: np.ndarray, tag: int) -> tuple[int, float] | None:
    """(angle index, distance fraction) of the nearest ray of one height that hit ``tag``."""
    hits = np.flatnonzero(rays[:, tag] > 0.5)
    if hits.size == 0:
        return None
    k = int(hits[np.argmin(rays[hits, DISTANCE])])
    return k, float(rays[k, DISTANCE])


class _Scripted(ABC):
    def __init__(self, ray_length: float = 20.0, epsilon: float = 0.0) -> None:
        if not ray_length > 0:
            raise ValueError(f"scripted soccer: ray_length must be > 0, got {ray_length!r}")
        if not 0.0 <= epsilon <= 1.0:
            raise ValueError(f"scripted soccer: epsilon must be in [0, 1], got {epsilon!r}")
        self.ray_length = float(ray_length)
        self.epsilon = float(epsilon)
        self.n_actions = 0
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Forget the memory; reseed the generator of the ``epsilon`` random actions."""
        self._rng = np.random.default_rng(seed)

    def __call__(self, obs: Any) -> int:
        action = self.act(_rays(obs))
        if self.epsilon > 0.0 and self._rng.random() < self.epsilon:
            return int(self._rng.integers(self.n_actions))
        return action

    @abstractmethod
    def act(self, rays: np.ndarray) -> int:
        """The player's action for these rays (its heuristic)."""


class ScriptedStriker(_Scripted):
    """Chase the ball, face it, and push it towards the opponent goal."""

    def __init__(self, ray_length: float = 20.0, epsilon: float = 0.0) -> None:
        super().__init__(ray_length, epsilon)
        self.n_actions = 7

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._last_side = 1.0  # +1: ball last seen on the left, -1: on the right
        self._ahead = 0  # steps since the ball was last straight ahead

    def act(self, rays: np.ndarray) -> int:
        low, high = rays
        ball = _nearest(low, BALL)
        self._ahead += 1
        if ball is None:
            if self._ahead <= 5:  # just slipped off the forward ray: still about ahead
                return S_FORWARD
            return S_TURN_LEFT if self._last_side > 0 else S_TURN_RIGHT
        k, frac = ball
        offset = RAY_OFFSETS[k]
        if k != FORWARD_RAY:
            self._last_side = 1.0 if offset > 0 else -1.0
            return S_TURN_LEFT if offset > 0 else S_TURN_RIGHT
        self._ahead = 0
        dist = frac * self.ray_length
        if dist > 3.0:
            return S_FORWARD
        # Close and straight ahead: kick it, unless that sends it the wrong way.
        own = _nearest(high, OWN_GOAL)
        if own is not None and abs(RAY_OFFSETS[own[0]]) < np.deg2rad(50):
            return S_RIGHT if self._last_side > 0 else S_LEFT
        goal = _nearest(high, OPPONENT_GOAL)
        if goal is not None and goal[0] != FORWARD_RAY:
            # goal left of the ball: move right, so that the ball lies on the way to it
            return S_RIGHT if RAY_OFFSETS[goal[0]] > 0 else S_LEFT
        return S_FORWARD


class ScriptedGoalie(_Scripted):
    """Stay on the line from the own goal's centre to the ball; clear close balls."""

    depth = 2.0
    """Assumed distance from the goal line (the goalie spawns 2 m in front of it)."""
    clear_range = 3.0
    """Step out to clear a ball closer than this (m) in front."""

    def __init__(self, ray_length: float = 20.0, epsilon: float = 0.0) -> None:
        super().__init__(ray_length, epsilon)
        self.n_actions = 5

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._lateral = 0.0  # own position, to the left of the pitch's long axis (m)
        self._ball: tuple[float, float] | None = None  # (ahead of the goalie, lateral)
        self._unseen = 0
        self._out = 0  # steps stepped out of position

    def act(self, rays: np.ndarray) -> int:
        low, high = rays
        length = self.ray_length
        right, left = high[RIGHT_RAY], high[LEFT_RAY]
        if right[WALL] > 0.5 and left[WALL] > 0.5:  # both side walls in view
            self._lateral = (right[DISTANCE] - left[DISTANCE]) * length / 2.0
        ball = _nearest(low, BALL)
        if ball is not None:
            k, frac = ball
            r = frac * length + BALL_RADIUS
            side = r * np.sin(RAY_OFFSETS[k])
            self._ball = (r * np.cos(RAY_OFFSETS[k]), self._lateral + side)
            self._unseen = 0
        else:
            self._unseen += 1
            if self._unseen > 40:
                self._ball = None
        if self._ball is None:
            target = 0.0
            ahead = np.inf
        else:
            ahead, ball_lateral = self._ball
            target = ball_lateral * self.depth / (self.depth + max(ahead, 0.0))
            close = ahead < self.clear_range and abs(ball_lateral - self._lateral) < 1.0
            if close and ball is not None:
                self._out += 1
                return G_FORWARD
        if self._out > 0 and ahead > self.clear_range:
            self._out -= 1
            return G_BACK
        limit = GOAL_HALF_WIDTH - 0.5
        error = float(np.clip(target, -limit, limit)) - self._lateral
        if error > 0.3:
            return G_LEFT
        if error < -0.3:
            return G_RIGHT
        return G_NOOP


def make_scripted(agent: str, **kwargs: Any) -> _Scripted:
    """The scripted player for ``agent``: ``policy(obs) -> int`` with ``policy.reset(seed)``.

    Keyword arguments: ``ray_length`` (must match the env's, default 20) and ``epsilon``
    (probability of a random action, default 0).
    """
    if agent not in AGENTS:
        raise ValueError(f"scripted soccer: unknown agent {agent!r}; agents: {', '.join(AGENTS)}")
    known = {"ray_length", "epsilon"}
    unknown = sorted(set(kwargs) - known)
    if unknown:
        raise ValueError(f"scripted soccer: unknown option {unknown[0]!r}; known: {sorted(known)}")
    cls = ScriptedGoalie if agent_kind(agent) == "goalie" else ScriptedStriker
    return cls(**kwargs)


__all__ = ["ScriptedGoalie", "ScriptedStriker", "make_scripted"]
