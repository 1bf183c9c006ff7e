"""Configuration of the USV duel: every keyword ``USVDuelEnv(**config)`` accepts.

``USVConfig.from_kwargs(**config)`` is the one place that checks a config: an unknown key or
a bad value raises ``ValueError`` naming the field.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

# The original Unity scene's reward values (SPEC section 2). Our defaults divide them:
# terminal values and the attacker's shaping by 100, the defender's shaping by 1000, so a
# terminal bonus is 10 and an episode's shaping sums to O(1) (PPO trains better on O(1)
# returns). ``RewardScales.original()`` restores these values.
ORIGINAL_REWARD_SCALES = {
    "target_distance": 0.01,
    "defender_proximity": 1.0,
    "attacker_distance": 0.1,
    "win": 1000.0,
    "lose": 1000.0,
    "out_of_bounds": 1000.0,
    "collision": 1000.0,
    "target_progress": 0.0,
    "closing": 0.0,
    "guard": 0.0,
}


@dataclass(frozen=True)
class RewardScales:
    """Weights of the named reward terms (``envs/usv/rewards.py``); all are >= 0.

    Each weight multiplies a term whose sign is built in (a penalty is negative).
    """

    target_distance: float = 1e-4
    """Attacker, per step: -scale * d(attacker, target) in metres (original 0.01)."""
    defender_proximity: float = 0.01
    """Attacker, per step: -scale / d(attacker, defender) in metres (original 1)."""
    attacker_distance: float = 1e-4
    """Defender, per step: -scale * d(defender, attacker) in metres (original 0.1)."""
    win: float = 10.0
    """+scale to the winner at the last step (original 1000)."""
    lose: float = 10.0
    """-scale to the loser at the last step (original 1000)."""
    out_of_bounds: float = 10.0
    """-scale to a boat that leaves the arena (instead of ``lose``; original 1000)."""
    collision: float = 10.0
    """-scale to both boats when their hulls collide (original 1000)."""
    target_progress: float = 0.1
    """Attacker, per step: scale * (d_before - shaping_gamma * d_now), d = d(attacker,
    target): F = gamma Phi(s') - Phi(s) with Phi = -scale * d. Not in the original (0 there):
    a potential-based term (Ng et al. 1999; its discounted sum is gamma^T Phi(s_T) -
    Phi(s_0), scale * (d_start - d_end) for gamma = 1) that rewards speed toward the goal at
    once."""
    closing: float = 0.1
    """Defender, per step: scale * (d_before - shaping_gamma * d_now), d = d(defender,
    attacker) (potential-based like ``target_progress``, not in the original)."""
    guard: float = 0.0
    """Defender, per step: scale * (shaping_gamma * d_now - d_before), d = d(attacker,
    target): the attacker's ``target_progress`` with the sign turned, F = gamma Phi(s') -
    Phi(s) with Phi = +scale * d. Not in the original; 0 by default (env v1's rewards).
    Where ``closing`` pays the defender for nearing the attacker (pursuit), this pays it for
    what it wins by: the attacker kept from the target, by capture or until the timeout."""

    @classmethod
    def original(cls) -> RewardScales:
        """The Unity scene's values: shaping 0.01 / 1 / 0.1, terminal +-1000."""
        return cls(**ORIGINAL_REWARD_SCALES)


@dataclass(frozen=True)
class USVConfig:
    """Physics, rules and rewards of the duel. Lengths in metres, forces in newtons."""

    max_steps: int = 1000
    """Decision steps per episode (the paper: 1000); reaching it ends the episode as a
    termination with outcome ``timeout`` (observation slot ``time_left`` counts down to 0)."""
    frame_skip: int = 5
    """Physics substeps per decision step (``mj_step(..., nstep=frame_skip)``)."""
    timestep: float = 0.02
    """Physics timestep in seconds; 0.02 x 5 gives Unity's 0.1 s decision period."""
    obs_range: float = 30.0
    """An agent sees the enemy only within this distance (``inf``: always)."""
    attacker_max_thrust: float = 10000.0
    """Attacker thrust at full throttle; with the hull's drag a top speed of ~5 m/s."""
    defender_max_thrust: float = 10000.0
    """Defender thrust at full throttle."""
    min_throttle: float = 0.2
    """Throttle at a0 = -1: throttle = min_throttle + (1 - min_throttle) * (clip(a0, -1, 1) +
    1) / 2, so the whole action range acts (v0 clamped a0 to [min_throttle, 1]); boats cannot
    stop or reverse."""
    max_rudder_deg: float = 40.0
    """Rudder angle at a1 = +-1, in degrees."""
    target_radius: float = 5.0
    """The attacker wins when its centre is this close to the target centre."""
    capture_radius: float = 5.0
    """The defender wins when the boats' centres are this close (checked before collision)."""
    collision_distance: float = 2.0
    """Hull contact: centres closer than this (half a hull length) is a collision that both
    boats lose. Capture is checked first, so with capture_radius >= collision_distance a
    collision never happens; configure a smaller capture_radius to make it reachable."""
    render_width: int = 480
    """Width of ``render()`` frames in pixels (at most 640, the model's offscreen buffer)."""
    render_height: int = 480
    """Height of ``render()`` frames in pixels (at most 640)."""
    reward_scales: RewardScales = field(default_factory=RewardScales)
    """Reward weights; pass a ``RewardScales``, a mapping of overrides, or ``"original"``."""
    shaping_gamma: float = 0.99
    """Discount of the potential-based progress terms (``target_progress``, ``closing``,
    ``guard``), in (0, 1]: set it to the learner's discount (``ppo.gamma``; 0.99 is the
    default of both), so the shaping adds no bias (Ng, Harada and Russell 1999). 1 gives v0's
    d_before - d_now."""

    @classmethod
    def from_kwargs(cls, **config: Any) -> USVConfig:
        """Build a config from keyword overrides, raising ``ValueError`` naming a bad field."""
        known = {f.name for f in dataclasses.fields(cls)}
        for key in config:
            if key not in known:
                raise ValueError(f"usv: unknown config field {key!r}; known: {sorted(known)}")
        if "reward_scales" in config:
            config["reward_scales"] = _reward_scales(config["reward_scales"])
        cfg = cls(**config)
        cfg.validate()
        return cfg

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first field with a bad value."""
        for name in ("max_steps", "frame_skip"):
            _positive_int(name, getattr(self, name))
        for name in ("render_width", "render_height"):
            _positive_int(name, getattr(self, name))
            if getattr(self, name) > 640:
                raise ValueError(f"usv: {name} must be at most 640, got {getattr(self, name)}")
        for name in (
            "timestep",
            "attacker_max_thrust",
            "defender_max_thrust",
            "target_radius",
            "capture_radius",
            "collision_distance",
        ):
            _positive_float(name, getattr(self, name))
        _positive_float("obs_range", self.obs_range, allow_inf=True)
        _number("min_throttle", self.min_throttle)
        if not 0.0 <= self.min_throttle <= 1.0:
            raise ValueError(f"usv: min_throttle must lie in [0, 1], got {self.min_throttle}")
        _number("shaping_gamma", self.shaping_gamma)
        if not 0.0 < self.shaping_gamma <= 1.0:
            raise ValueError(f"usv: shaping_gamma must lie in (0, 1], got {self.shaping_gamma}")
        _positive_float("max_rudder_deg", self.max_rudder_deg)
        if self.max_rudder_deg > 90.0:
            raise ValueError(f"usv: max_rudder_deg must be at most 90, got {self.max_rudder_deg}")
        if not isinstance(self.reward_scales, RewardScales):
            raise ValueError("usv: reward_scales must be a RewardScales, a mapping or 'original'")
        for f in dataclasses.fields(RewardScales):
            value = getattr(self.reward_scales, f.name)
            _number(f"reward_scales.{f.name}", value)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(
                    f"usv: reward_scales.{f.name} must be finite and >= 0, got {value}"
                )


def _reward_scales(value: Any) -> Any:
    if isinstance(value, RewardScales):
        return value
    if isinstance(value, str):
        if value == "original":
            return RewardScales.original()
        raise ValueError(f"usv: reward_scales: unknown preset {value!r}; known: 'original'")
    if isinstance(value, Mapping):
        terms = {f.name for f in dataclasses.fields(RewardScales)}
        for key in value:
            if key not in terms:
                raise ValueError(
                    f"usv: unknown reward term reward_scales.{key!s}; known: {sorted(terms)}"
                )
        return RewardScales(**value)
    raise ValueError(
        f"usv: reward_scales must be a RewardScales, a mapping or 'original', "
        f"got {type(value).__name__}"
    )


def _number(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"usv: {name} must be a number, got {value!r}")


def _positive_int(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise ValueError(f"usv: {name} must be a positive int, got {value!r}")


def _positive_float(name: str, value: Any, allow_inf: bool = False) -> None:
    _number(name, value)
    if not value > 0.0 or (math.isinf(value) and not allow_inf) or math.isnan(value):
        kind = "a positive number (inf allowed)" if allow_inf else "a positive finite number"
        raise ValueError(f"usv: {name} must be {kind}, got {value!r}")
