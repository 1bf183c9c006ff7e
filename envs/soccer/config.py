"""Configuration of the 2v2 soccer scene: episode length, physics stepping, rays, rewards.

Every field can be overridden by a keyword argument of ``SoccerEnv``; an unknown key
or a bad value raises ``ValueError`` naming the field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

# The offscreen framebuffer declared in soccer.xml (<visual><global offwidth/offheight>).
MAX_RENDER_WIDTH = 1280
MAX_RENDER_HEIGHT = 720


@dataclass(frozen=True)
class SoccerConfig:
    """Knobs of the soccer scene. Defaults follow SPEC section 3 (ML-Agents SoccerTwos)."""

    max_steps: int = 1000
    """Decision steps before the episode is truncated (outcome ``timeout``)."""
    frame_skip: int = 5
    """Physics steps (of 0.01 s) per decision step: 0.05 s of play per step."""
    ray_length: float = 20.0
    """Length of every observation ray (SPEC: 20); distances are reported over it."""
    spawn_jitter: float = 1.0
    """Scale of the random offsets of the players' spawn points (0: fixed spawns)."""
    ball_jitter: float = 1.0
    """Half-width (m) of the square around the centre spot the ball spawns in."""

    # Reward scales (SPEC section 3, later ML-Agents SoccerTwos values). Each term is
    # 1 when its event happens (0 otherwise) times its scale; see env._term_*.
    striker_scored: float = 1.0
    """Striker: its team scored."""
    striker_conceded: float = -0.1
    """Striker: the other team scored."""
    striker_existential: float = -1.0 / 3000.0
    """Striker: every step (urges it to score quickly)."""
    goalie_scored: float = 0.1
    """Goalie: its team scored."""
    goalie_conceded: float = -1.0
    """Goalie: its goal was conceded."""
    goalie_existential: float = 1.0 / 3000.0
    """Goalie: every step (rewards keeping the goal safe)."""

    # Potential-based shaping (Ng, Harada and Russell 1999), not in ML-Agents' scene (0
    # there and by default here): F = gamma * Phi(s') - Phi(s) per step, gamma =
    # ``shaping_gamma``, so its discounted sum over an episode is gamma^T Phi(s_T) -
    # Phi(s_0) whatever happens in between, and the optimal policies stay the same.
    striker_ball_progress: float = 0.0
    """Striker, per step: scale * (d_before - shaping_gamma * d_now), d = distance (m) of the
    ball from the centre of the goal its team attacks (Phi = -scale * d)."""
    goalie_ball_progress: float = 0.0
    """Goalie, per step: the same term as ``striker_ball_progress`` (the ball moving
    towards the other goal), with its own scale."""
    striker_ball_approach: float = 0.0
    """Striker, per step: scale * (d_before - shaping_gamma * d_now), d = distance (m) of the
    striker from the ball (Phi = -scale * d): rewards going to the ball."""
    goalie_ball_guard: float = 0.0
    """Goalie, per step: scale * (d_before - shaping_gamma * d_now), d = distance (m) of the
    goalie from the segment between the centre of the goal its team defends and the ball
    (Phi = -scale * d): rewards standing between the ball and its own goal."""
    shaping_gamma: float = 0.99
    """Discount of the shaping terms, in (0, 1]: the learner's ``ppo.gamma`` (0.99 is the
    default of both), so the shaping adds no bias. 1: d_before - d_now."""

    render_width: int = 640
    """Width of ``render()`` frames in pixels."""
    render_height: int = 360
    """Height of ``render()`` frames in pixels."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type == "int":
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ValueError(f"soccer config: {f.name} must be an int, got {value!r}")
            elif isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"soccer config: {f.name} must be a number, got {value!r}")
            elif not math.isfinite(value):
                raise ValueError(f"soccer config: {f.name} must be finite, got {value!r}")
        for name in ("max_steps", "frame_skip", "render_width", "render_height"):
            if getattr(self, name) < 1:
                raise ValueError(f"soccer config: {name} must be >= 1, got {getattr(self, name)}")
        if self.ray_length <= 0:
            raise ValueError(f"soccer config: ray_length must be > 0, got {self.ray_length}")
        for name in ("spawn_jitter", "ball_jitter"):
            if getattr(self, name) < 0:
                raise ValueError(f"soccer config: {name} must be >= 0, got {getattr(self, name)}")
        shaping = ("striker_ball_progress", "goalie_ball_progress", "striker_ball_approach",
                   "goalie_ball_guard")  # fmt: skip
        for name in shaping:
            if getattr(self, name) < 0:
                raise ValueError(f"soccer config: {name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 < self.shaping_gamma <= 1.0:
            raise ValueError(
                f"soccer config: shaping_gamma must lie in (0, 1], got {self.shaping_gamma}"
            )
        if self.ball_jitter > 5.0:
            raise ValueError(f"soccer config: ball_jitter must be <= 5, got {self.ball_jitter}")
        if self.spawn_jitter > 2.0:
            raise ValueError(f"soccer config: spawn_jitter must be <= 2, got {self.spawn_jitter}")
        if self.render_width > MAX_RENDER_WIDTH or self.render_height > MAX_RENDER_HEIGHT:
            raise ValueError(
                f"soccer config: render_width x render_height must fit "
                f"{MAX_RENDER_WIDTH}x{MAX_RENDER_HEIGHT}, got "
                f"{self.render_width}x{self.render_height}"
            )

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> SoccerConfig:
        """Build a config from keyword overrides, rejecting unknown keys by name."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ValueError(
                f"soccer config: unknown field {unknown[0]!r}; known: {', '.join(sorted(known))}"
            )
        return cls(**kwargs)
