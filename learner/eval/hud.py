"""The heads-up display of an episode video: what a viewer needs to follow the play, drawn
into each frame. Frames in, frames out (``(H, W, 3)`` uint8 numpy arrays); nothing here
plays, renders or writes files (``learner.eval.recording`` plays and renders,
``learner.eval.video`` writes).

``hud_text(env_name, env, step, actions, ending)`` says what to show, per env:

- USV duel: the step, each boat's throttle and rudder, the attacker's distance to the
  target and the boats' distance apart, and the outcome once the episode is over;
- soccer: the step, the score, each player's action by name, and the outcome;
- any other env: the step and each agent's action.

``draw_hud(frame, lines, banner, above)`` draws the lines on a translucent band at the
top-left (or, ``above``, on a strip added above the frame, so that they hide none of the
play: soccer's goals are at the frame's sides) and the banner (the outcome) across the
bottom; text is rasterised with Pillow's built-in font, scaled to the frame's size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

WHITE = (255, 255, 255)
AGENT_COLOURS = {  # the colours the scenes draw the agents in, for their HUD lines
    "attacker": (255, 110, 100),
    "defender": (255, 220, 90),
    "blue_goalie": (120, 170, 255),
    "blue_striker": (120, 170, 255),
    "red_goalie": (255, 120, 120),
    "red_striker": (255, 120, 120),
}
# soccer's discrete actions by name (envs/soccer/env.py's GOALIE_MOVES, STRIKER_MOVES)
SOCCER_ACTIONS = {
    "goalie": ("noop", "forward", "back", "right", "left"),
    "striker": ("noop", "forward", "back", "turn left", "turn right", "left", "right"),
}


@dataclass(frozen=True)
class HudLine:
    text: str
    colour: tuple[int, int, int] = WHITE


@dataclass(frozen=True)
class Hud:
    """What one frame shows: ``lines``, the ``banner`` (the outcome; ``""`` while the
    episode runs), and where the lines go (``above``: on a strip above the frame)."""

    lines: list[HudLine]
    banner: str = ""
    above: bool = False


# -- what to show --------------------------------------------------------------------------
def hud_text(
    env_name: str,
    env: Any,
    step: int,
    actions: dict[str, Any],
    ending: dict[str, dict[str, Any]] | None = None,
) -> Hud:
    """The HUD of one frame: ``step`` decision steps done, ``actions`` the actions of that
    step (``{}`` at the reset), ``ending`` once the episode is over: each agent's
    ``{"outcome": str, "success": bool}`` (its last ``infos``)."""
    ending = ending or {}
    if env_name == "usv":
        return _usv(env, step, actions, ending)
    if env_name == "soccer":
        return _soccer(env, step, actions, ending)
    lines = [HudLine(f"step {step}")]
    lines += [HudLine(f"{a}: {_fmt_action(actions[a])}") for a in sorted(actions)]
    banner = ", ".join(f"{a}: {e.get('outcome', '')}" for a, e in sorted(ending.items()))
    return Hud(lines, banner)


def _usv(env, step: int, actions: dict, ending: dict) -> Hud:
    from envs.usv.actions import throttle

    cfg = env.config
    lines = [HudLine(f"step {step}/{cfg.max_steps}")]
    for agent in env.possible_agents:
        if agent in actions:
            a0, a1 = (float(x) for x in np.asarray(actions[agent], float).reshape(-1)[:2])
            power = 100 * throttle(a0, cfg.min_throttle)
            rudder = cfg.max_rudder_deg * min(max(a1, -1.0), 1.0)
            text = f"{agent:<8} throttle {power:3.0f}%  rudder {rudder:+3.0f} deg"
        else:
            text = f"{agent:<8} -"
        lines.append(HudLine(text, AGENT_COLOURS.get(agent, WHITE)))
    pos = env.positions()
    (cx, cy) = env.plot_layout()["circles"][0]["centre"]
    ax, ay = pos["attacker"]
    dx, dy = pos["defender"]
    lines.append(
        HudLine(
            f"attacker to target {math.hypot(ax - cx, ay - cy):5.1f} m"
            f"   apart {math.hypot(ax - dx, ay - dy):5.1f} m"
        )
    )
    banner = ""
    if ending:
        winners = [a for a in env.possible_agents if ending.get(a, {}).get("success")]
        name = str(next(iter(ending.values())).get("outcome", "")).replace("_", " ")
        banner = f"{name}: {' and '.join(winners)} wins" if winners else f"{name}: no winner"
    return Hud(lines, banner)


def _soccer(env, step: int, actions: dict, ending: dict) -> Hud:
    blue = int(ending.get("blue_striker", {}).get("outcome") == "scored")
    red = int(ending.get("red_striker", {}).get("outcome") == "scored")
    lines = [HudLine(f"step {step}/{env.config.max_steps}    blue {blue} - {red} red")]
    for team in ("blue", "red"):
        moves = []
        for agent in env.possible_agents:
            if env.agent_team(agent) != team:
                continue
            kind, name = env.agent_kind(agent), "-"
            if agent in actions:
                index = int(np.asarray(actions[agent]).reshape(-1)[0])
                names = SOCCER_ACTIONS.get(kind, ())
                name = names[index] if 0 <= index < len(names) else str(index)
            moves.append(f"{kind} {name:<10}")
        lines.append(
            HudLine(f"{team:<5} {'  '.join(moves)}".rstrip(), AGENT_COLOURS[f"{team}_goalie"])
        )
    banner = ""
    if ending:
        banner = "goal for blue" if blue else "goal for red" if red else "time up, no goal"
        banner += f"  (blue {blue} - {red} red)"
    return Hud(lines, banner, above=True)


def _fmt_action(action: Any) -> str:
    arr = np.asarray(action).reshape(-1)
    if arr.dtype.kind in "iu":
        return " ".join(str(int(v)) for v in arr)
    return " ".join(f"{float(v):+.2f}" for v in arr)


# -- drawing -------------------------------------------------------------------------------
def draw_hud(
    frame: np.ndarray, lines: list[HudLine], banner: str = "", above: bool = False
) -> np.ndarray:
    """A copy of ``frame`` with ``lines`` on a translucent dark band at the top-left (or,
    ``above``, on a dark strip added above the frame: the result is taller) and ``banner``
    (if any) on a band across the bottom; the text scales with the frame."""
    from PIL import Image, ImageDraw

    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"draw_hud: expected an (H, W, 3) uint8 frame, got {frame.shape}")
    height, width = frame.shape[:2]
    size = max(9, round(min(width, height) / 32), round(width / 44))
    font = _font(size)
    pad, step = max(2, size // 3), round(size * 1.25)
    band_h = 2 * pad + step * len(lines) if lines else 0
    out = frame.astype(np.float32)
    if above and lines:
        strip = np.full((band_h + (band_h % 2), width, 3), 20.0, np.float32)  # even height
        out = np.concatenate([strip, out])
    elif lines:
        band_w = min(width, 2 * pad + max(_text_width(font, ln.text) for ln in lines))
        _darken(out, 0, 0, band_w, band_h)
    if banner:
        big = _font(round(size * 1.5))
        bh = round(size * 1.5 * 1.25) + 2 * pad
        _darken(out, 0, out.shape[0] - bh, width, out.shape[0], 0.7)
    image = Image.fromarray(out.round().astype(np.uint8))
    draw = ImageDraw.Draw(image)
    for i, line in enumerate(lines):
        draw.text((pad, pad + i * step), line.text, fill=line.colour, font=font)
    if banner:
        tw = _text_width(big, banner)
        y = out.shape[0] - bh + pad
        draw.text((max(pad, (width - tw) // 2), y), banner, fill=WHITE, font=big)
    return np.asarray(image)


def _darken(out: np.ndarray, x0: int, y0: int, x1: int, y1: int, alpha: float = 0.55) -> None:
    out[y0:y1, x0:x1] *= 1.0 - alpha


def _font(size: int):
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def _text_width(font, text: str) -> int:
    left, _, right, _ = font.getbbox(text)
    return int(right - left)
