"""Scripted reference players of the USV duel.

They read the same observation a learned agent gets (slots in ``USVDuelEnv``'s docstring;
they use slots 0..11, not ``time_left``) and return an action ``np.float32`` array of shape
(2,): [throttle, rudder]. All steer with a proportional rudder on the heading error, full
throttle (a0 = 1: full thrust in v0 and v1 alike).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from envs.usv.env import ATTACKER, DEFENDER, POS_SCALE, VEL_SCALE

_TWO_PI = 2.0 * math.pi


def world_frame(obs: np.ndarray) -> list[float]:
    """Slots 0..11 of the observation with their vectors turned back into the world frame
    (12 floats): own position relative to the target, cos/sin heading, own velocity,
    distance, visibility, the enemy's relative position and velocity (the players below
    reason in world coordinates; ``time_left``, slot 12, is dropped)."""
    o = obs.tolist()
    c, s = o[2], o[3]

    def world(fwd: float, port: float) -> tuple[float, float]:
        return fwd * c - port * s, fwd * s + port * c

    tx, ty = world(o[0], o[1])
    vx, vy = world(o[4], o[5])
    ex, ey = world(o[8], o[9])
    evx, evy = world(o[10], o[11])
    return [-tx, -ty, c, s, vx, vy, o[6], o[7], ex, ey, evx, evy]


def _rudder_towards(obs: np.ndarray, dx: float, dy: float, gain: float) -> float:
    """Rudder in [-1, 1] turning the bow towards the direction (dx, dy); positive is to port."""
    error = math.atan2(dy, dx) - math.atan2(obs[3], obs[2])
    error = (error + math.pi) % _TWO_PI - math.pi
    return min(max(gain * error, -1.0), 1.0)


def _patrol_direction(px: float, py: float, radius: float) -> tuple[float, float]:
    """Direction that follows the circle of ``radius`` around the target counter-clockwise,
    from the position (px, py) relative to the target: the tangent plus a radial correction."""
    r = max(math.hypot(px, py), 1e-6)
    inward = min(max((r - radius) / radius, -1.0), 1.0) * 2.0
    return -py / r - inward * px / r, px / r - inward * py / r


class ScriptedDefender:
    """Intercepts the attacker: pure pursuit of a lead point, where the attacker will be.

    The lead time t solves |r + v t| = ``speed`` * t (r, v: the attacker's relative position
    and its velocity), the time at which a boat at ``speed`` m/s could meet it on a straight
    course; it is scaled by ``lead`` and capped at ``max_lead_time`` (no solution: the cap).
    While the attacker is out of sight it patrols a circle of ``patrol_radius`` metres around
    the target (counter-clockwise).
    """

    def __init__(
        self,
        lead: float = 1.0,
        speed: float = 5.0,
        max_lead_time: float = 4.0,
        patrol_radius: float = 6.0,
        gain: float = 2.0,
    ) -> None:
        self.lead, self.speed, self.max_lead_time = lead, speed, max_lead_time
        self.patrol_radius, self.gain = patrol_radius, gain

    def reset(self, seed: int | None = None) -> None:
        """Deterministic: nothing to reset."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = world_frame(obs)
        if o[7] > 0.5:
            rx, ry = o[8] * POS_SCALE, o[9] * POS_SCALE
            evx, evy = (o[4] + o[10]) * VEL_SCALE, (o[5] + o[11]) * VEL_SCALE
            t = min(self.lead * _intercept_time(rx, ry, evx, evy, self.speed), self.max_lead_time)
            dx, dy = rx + evx * t, ry + evy * t
        else:
            dx, dy = _patrol_direction(o[0] * POS_SCALE, o[1] * POS_SCALE, self.patrol_radius)
        return np.array((1.0, _rudder_towards(o, dx, dy, self.gain)), dtype=np.float32)


def _intercept_time(rx: float, ry: float, vx: float, vy: float, speed: float) -> float:
    """Smallest t > 0 with |r + v t| = speed * t, or inf if there is none."""
    a = vx * vx + vy * vy - speed * speed
    b = 2.0 * (rx * vx + ry * vy)
    c = rx * rx + ry * ry
    if abs(a) < 1e-9:
        return -c / b if b < 0.0 else math.inf
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return math.inf
    roots = ((-b - math.sqrt(disc)) / (2.0 * a), (-b + math.sqrt(disc)) / (2.0 * a))
    positive = [t for t in roots if t > 0.0]
    return min(positive) if positive else math.inf


class ScriptedAttacker:
    """Heads for the target and evades the defender.

    When a visible defender is nearer than ``dodge_distance`` metres and the straight course
    to the target passes within ``clearance`` metres of it, the attacker steers along the
    tangent of that clearance circle, on the side nearer the target course. Near the arena's
    edge it turns inwards.
    """

    def __init__(
        self,
        clearance: float = 12.0,
        dodge_distance: float = 25.0,
        wall_margin: float = 6.0,
        gain: float = 2.0,
    ) -> None:
        self.clearance, self.dodge_distance = clearance, dodge_distance
        self.wall_margin, self.gain = wall_margin, gain

    def reset(self, seed: int | None = None) -> None:
        """Deterministic: nothing to reset."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = world_frame(obs)
        tx, ty = -o[0] * POS_SCALE, -o[1] * POS_SCALE  # to the target, metres
        target_bearing = math.atan2(ty, tx)
        bearing = target_bearing
        if o[7] > 0.5:
            rx, ry = o[8] * POS_SCALE, o[9] * POS_SCALE
            d = math.hypot(rx, ry)
            enemy_bearing = math.atan2(ry, rx)
            off = (target_bearing - enemy_bearing + math.pi) % _TWO_PI - math.pi
            if d < min(self.dodge_distance, math.hypot(tx, ty) + self.clearance):
                half_width = math.asin(min(1.0, self.clearance / d))
                if abs(off) < half_width:  # the course to the target passes the defender
                    bearing = enemy_bearing + math.copysign(half_width, off)
        dx, dy = math.cos(bearing), math.sin(bearing)
        # Turn inwards near the edges (own position in metres from the arena's centre).
        limit = POS_SCALE - self.wall_margin
        px, py = o[0] * POS_SCALE, o[1] * POS_SCALE
        if abs(px) > limit:
            dx -= math.copysign(2.0, px)
        if abs(py) > limit:
            dy -= math.copysign(2.0, py)
        return np.array((1.0, _rudder_towards(o, dx, dy, self.gain)), dtype=np.float32)


class RandomPlayer:
    """Uniform random actions in [-1, 1]^2 from its own seeded generator (a baseline)."""

    def __init__(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self._rng.uniform(-1.0, 1.0, 2).astype(np.float32)


def make_scripted(agent: str, style: str = "heuristic", **kwargs: Any):
    """The scripted player for ``agent``: ``style="heuristic"`` (``ScriptedAttacker`` or
    ``ScriptedDefender``, ``kwargs`` their parameters) or ``"random"`` (``RandomPlayer``)."""
    if agent not in (ATTACKER, DEFENDER):
        raise ValueError(f"usv: unknown agent {agent!r}; agents are {[ATTACKER, DEFENDER]}")
    if style == "random":
        return RandomPlayer(**kwargs)
    if style != "heuristic":
        raise ValueError(f"usv: unknown scripted style {style!r}; known: 'heuristic', 'random'")
    cls = ScriptedAttacker if agent == ATTACKER else ScriptedDefender
    try:
        return cls(**kwargs)
    except TypeError as err:
        raise ValueError(f"usv: bad parameters for the scripted {agent}: {err}") from None
