"""One episode of a match, rendered offscreen frame by frame with its HUD: what
``mpo plot video`` writes to a file and what the training runs send to TensorBoard
(``video_every``). Plays through ``learner.eval.matchup.rollout`` (the same start state as
episode ``episode`` of an evaluation with that seed); draws with ``learner.eval.hud``;
writes nothing (``learner.eval.video`` does)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

import envs
from learner.eval.hud import draw_hud, hud_text
from learner.eval.matchup import Side, rollout

HOLD_SECONDS = 1.5  # the last frame (the outcome) stays this long


@dataclass
class Recording:
    frames: list[np.ndarray]
    fps: int  # frames per second that play the episode in real time
    steps: int  # decision steps of the episode
    outcome: dict[str, str] = field(default_factory=dict)


def record_episode(
    env_name: str,
    env_config: dict[str, Any],
    sides: dict[str, Side],
    seed: int,
    episode: int = 0,
    every: int = 1,
    hud: bool = True,
    size: tuple[int, int] | None = None,
) -> Recording:
    """Play episode ``episode`` of the match ``sides`` (one per agent) and keep every
    ``every``-th frame (and the last), each with its HUD (``hud``), ``size`` = (width,
    height) of the frames or the env's default; the last frame is held ``HOLD_SECONDS``."""
    if every < 1:
        raise ValueError(f"record_episode: every must be >= 1, got {every}")
    config = {**env_config, "render_mode": "rgb_array"}
    if size is not None:
        config.update(render_width=size[0], render_height=size[1])
    env = envs.make(env_name, **config)
    frames: list[np.ndarray] = []
    step = [0]  # decision steps done: the reset's frame is step 0

    def on_step(e, actions: dict, ending: dict) -> None:
        if actions:
            step[0] += 1
        if step[0] % every == 0 or ending:
            frame = e.render()
            if hud:
                shown = hud_text(env_name, e, step[0], actions, ending)
                frame = draw_hud(frame, shown.lines, shown.banner, shown.above)
            frames.append(frame)

    try:
        outcome = rollout(env, sides, env_name, seed, episode, on_step)
        fps = max(1, round(env.metadata.get("render_fps", 10) / every))
    finally:
        env.close()
    frames += [frames[-1]] * round(HOLD_SECONDS * fps)
    return Recording(frames=frames, fps=fps, steps=step[0], outcome=outcome)
