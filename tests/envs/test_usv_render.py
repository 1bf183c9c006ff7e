"""USV duel: rgb_array frames from the top-down camera show the arena, both boats and target."""

from __future__ import annotations

import math

import matplotlib.image as mpimg
import numpy as np
import pytest

from envs.usv import USVDuelEnv
from tests.envs.test_usv import place

SIZE = 480
HALF_VIEW = 126.0 * math.tan(math.radians(22.5))  # camera 126 m up, fovy 45 deg: ~52.2 m


def pixel(x: float, y: float) -> tuple[int, int]:
    """(row, col) of the world point (x, y) in a SIZE x SIZE top-down frame."""
    col = SIZE / 2 * (1 + (x - 50.0) / HALF_VIEW)
    row = SIZE / 2 * (1 - (y - 50.0) / HALF_VIEW)
    return int(row), int(col)


# Lit colours of usv.xml's rgba: red attacker hull, yellow defender hull, green target disc.
COLOURS = {
    "red": lambda r, g, b: (r > 200) & (g < 120) & (b < 120),
    "yellow": lambda r, g, b: (r > 200) & (g > 200) & (b < 120),
    "green": lambda r, g, b: (g > 200) & (r < 150) & (b < 180),
    "blue": lambda r, g, b: (b > r + 60) & (b > g + 30),
}


def colour_near(frame: np.ndarray, x: float, y: float, colour: str, radius: int = 6) -> int:
    """How many pixels within ``radius`` of the world point (x, y) have ``colour``."""
    r, c = pixel(x, y)
    patch = frame[r - radius : r + radius + 1, c - radius : c + radius + 1].astype(int)
    return int(COLOURS[colour](patch[..., 0], patch[..., 1], patch[..., 2]).sum())


@pytest.fixture
def frame(tmp_path) -> np.ndarray:
    env = USVDuelEnv(render_mode="rgb_array", render_width=SIZE, render_height=SIZE)
    env.reset(seed=0)
    place(env, (22.0, 70.0, -0.6), (70.0, 30.0, 2.6))
    image = env.render()  # offscreen GL (MUJOCO_GL=egl) is installed by deploy/setup.sh
    env.close()
    assert env._renderer is None
    path = tmp_path / "usv.png"
    mpimg.imsave(path, image)
    assert path.stat().st_size > 2000
    assert image.dtype == np.uint8 and image.shape == (SIZE, SIZE, 3)
    reloaded = (mpimg.imread(path)[..., :3] * 255).round().astype(np.uint8)
    assert np.array_equal(reloaded, image)
    return image


def test_frame_shows_the_water_both_boats_and_the_target(frame):
    assert frame.std() > 10  # not blank
    assert colour_near(frame, 80.0, 80.0, "blue", radius=20) > 1500  # open water
    assert colour_near(frame, 22.0, 70.0, "red") >= 20  # attacker hull at its position
    assert colour_near(frame, 70.0, 30.0, "yellow") >= 20  # defender hull at its position
    assert colour_near(frame, 46.0, 50.0, "green", radius=3) == 49  # inside the 5 m target disc
    assert colour_near(frame, 50.0, 60.0, "green", radius=3) == 0  # outside it
    assert colour_near(frame, 22.0, 70.0, "yellow") == 0
    assert colour_near(frame, 70.0, 30.0, "red") == 0
    border = frame[pixel(50.0, 0.0)[0] - 1 : pixel(50.0, 0.0)[0] + 2, SIZE // 2]
    assert border.max() > 200  # the white arena border at y = 0


def test_render_without_render_mode_returns_none():
    env = USVDuelEnv()
    env.reset(seed=0)
    assert env.render() is None
