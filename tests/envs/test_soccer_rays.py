"""Ray observations with hand-placed scenes: tags, distances, per-team goals, exclusions."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from envs.soccer import AGENTS, SoccerEnv
from envs.soccer.env import BALL_RADIUS
from envs.soccer.rays import (
    BALL,
    DISTANCE,
    FORWARD_RAY,
    N_ANGLES,
    NO_HIT,
    OPPONENT,
    OPPONENT_GOAL,
    OWN_GOAL,
    RAY_ANGLES_DEG,
    RAY_GEOMGROUP,
    RAY_HEIGHTS,
    RAY_OFFSETS,
    RAY_WIDTH,
    TAGS,
    TEAMMATE,
    WALL,
    ray_slice,
)

LENGTH = 20.0
LOW, HIGH = 0, 1
LEFT_RAY = RAY_ANGLES_DEG.index(180.0)
RIGHT_RAY = RAY_ANGLES_DEG.index(0.0)


def scene(**placements) -> SoccerEnv:
    """Players parked in the corners, then the given placements (name -> (x, y[, yaw]))."""
    env = SoccerEnv()
    env.reset(seed=0)
    parked = {
        "blue_goalie": (-15.0, 9.0, 0.0),
        "blue_striker": (-13.0, 9.0, 0.0),
        "red_goalie": (15.0, -9.0, np.pi),
        "red_striker": (13.0, -9.0, np.pi),
        "ball": (0.0, -9.0),
    }
    for name, where in {**parked, **placements}.items():
        env.place(name, *where)
    return env


def ray(env: SoccerEnv, agent: str, height: int, angle_index: int) -> tuple[str, float]:
    """(tag name or "none", distance in metres) of one ray of ``agent``."""
    r = env.observations()[agent][ray_slice(height, angle_index)]
    hot = np.flatnonzero(r[:DISTANCE])
    assert len(hot) == 1 and r[hot[0]] == 1.0  # exactly one of the 6 tags or the no-hit flag
    tag = "none" if hot[0] == NO_HIT else TAGS[hot[0]]
    if tag == "none":
        assert r[DISTANCE] == 1.0
    return tag, float(r[DISTANCE]) * LENGTH


def test_angle_layout_is_the_ml_agents_front_half_circle():
    assert RAY_ANGLES_DEG == (0.0, 45.0, 90.0, 135.0, 180.0, 110.0, 70.0)
    np.testing.assert_allclose(np.rad2deg(RAY_OFFSETS), [-90, -45, 0, 45, 90, 20, -20])
    assert RAY_ANGLES_DEG[FORWARD_RAY] == 90.0


@pytest.mark.parametrize("yaw", [0.0, 0.7, np.pi, -2.0])
def test_ball_straight_ahead_at_5m(yaw):
    heading = np.array([np.cos(yaw), np.sin(yaw)])
    ball = 5.0 * heading
    env = scene(blue_striker=(0.0, 0.0, yaw), ball=tuple(ball))
    tag, dist = ray(env, "blue_striker", LOW, FORWARD_RAY)
    assert tag == "ball"
    assert dist == pytest.approx(5.0 - BALL_RADIUS, abs=1e-6)  # the ball's near surface
    assert abs(dist - 5.0) <= BALL_RADIUS + 1e-9
    # the high ray passes over the ball
    assert ray(env, "blue_striker", HIGH, FORWARD_RAY)[0] != "ball"
    # and no other low ray sees it
    for k in range(N_ANGLES):
        if k != FORWARD_RAY:
            assert ray(env, "blue_striker", LOW, k)[0] != "ball"


def test_ball_on_the_left_and_on_a_diagonal():
    env = scene(blue_striker=(0.0, 0.0, 0.0), ball=(0.0, 4.0))  # +y is left when facing +x
    assert ray(env, "blue_striker", LOW, LEFT_RAY) == ("ball", pytest.approx(4.0 - BALL_RADIUS))
    k = RAY_ANGLES_DEG.index(45.0)  # 45 degrees to the right of ahead
    env = scene(blue_striker=(0.0, 0.0, 0.0), ball=(3.0, -3.0))
    assert ray(env, "blue_striker", LOW, k) == ("ball", pytest.approx(np.hypot(3, 3) - 0.35))


def test_walls_at_the_expected_distances():
    env = scene(blue_striker=(0.0, 2.0, 0.0))
    assert ray(env, "blue_striker", HIGH, LEFT_RAY) == ("wall", pytest.approx(8.0))
    assert ray(env, "blue_striker", HIGH, RIGHT_RAY) == ("wall", pytest.approx(12.0))
    # straight ahead at x = 0 the end wall is 16 away, but past x = 16 - ... it is a goal
    env = scene(blue_striker=(0.0, 7.0, 0.0))
    assert ray(env, "blue_striker", HIGH, FORWARD_RAY) == ("wall", pytest.approx(16.0))
    env = scene(blue_striker=(-10.0, 7.0, 0.0))
    assert ray(env, "blue_striker", HIGH, FORWARD_RAY) == ("none", 20.0)  # 26 m: too far


def test_own_and_opponent_goal_for_both_teams():
    # blue defends -x, red defends +x; the goal mouth is 0.3 behind the goal line
    mouth = 16.25
    for agent, own_sign in (("blue_striker", -1.0), ("red_striker", 1.0)):
        for facing, expected in ((own_sign, "own_goal"), (-own_sign, "opponent_goal")):
            yaw = 0.0 if facing > 0 else np.pi
            env = scene(**{agent: (facing * 8.0, 0.0, yaw)})
            tag, dist = ray(env, agent, HIGH, FORWARD_RAY)
            assert (tag, dist) == (expected, pytest.approx(mouth - 8.0)), (agent, facing)
    # mirrored scenes give identical observations: blue at (-8, 1) facing -x sees what
    # red at (8, -1) facing +x sees, tag for tag
    env = scene(
        blue_goalie=(-14.0, 2.0, 0.0),
        red_goalie=(14.0, -2.0, np.pi),
        blue_striker=(-8.0, 1.0, np.pi),
        red_striker=(8.0, -1.0, 0.0),
        ball=(0.0, 0.0),
    )
    obs = env.observations()
    np.testing.assert_allclose(obs["blue_striker"], obs["red_striker"], atol=1e-5)
    assert obs["blue_striker"].reshape(2, 7, 8)[HIGH, FORWARD_RAY, OWN_GOAL] == 1.0


def test_teammate_opponent_tags_and_own_body_excluded():
    env = scene(
        blue_striker=(0.0, 0.0, 0.0),
        blue_goalie=(4.0, 0.0, 0.0),
        red_striker=(0.0, 3.0, np.pi),
        ball=(0.0, -9.0),
    )
    # the striker's rays start inside its own box (half-size 0.5) and do not stop there
    assert ray(env, "blue_striker", HIGH, FORWARD_RAY) == ("teammate", pytest.approx(3.5))
    assert ray(env, "blue_striker", LOW, LEFT_RAY) == ("opponent", pytest.approx(2.5))
    # the red striker faces -x: blue_striker is on its left (-y is its left)
    assert ray(env, "red_striker", HIGH, LEFT_RAY) == ("opponent", pytest.approx(2.5))
    obs = env.observations()
    for agent in AGENTS:
        o = obs[agent].reshape(14, 8)
        assert np.all(o[:, :DISTANCE].sum(axis=1) == 1.0)
        assert np.all((o[:, DISTANCE] > 0.0) & (o[:, DISTANCE] <= 1.0))
    assert TAGS[TEAMMATE] == "teammate" and TAGS[OPPONENT] == "opponent"


def reference_rays(env: SoccerEnv, agent: str) -> tuple[np.ndarray, np.ndarray]:
    """(tag, distance) of all 14 rays cast one by one with mj_ray at both true heights."""
    m, d = env.model, env.data
    i = AGENTS.index(agent)
    team = 0 if agent.startswith("blue") else 1
    body = m.body(agent).id
    x, y, yaw = d.xpos[body][0], d.xpos[body][1], d.qpos[env._qpos_yaw[i]]
    tables = env._sensor._onehot.argmax(axis=2)  # back from one-hot rows to tag ids
    tags = np.full((2, N_ANGLES), NO_HIT)
    dist = np.full((2, N_ANGLES), LENGTH)
    geom = np.zeros(1, dtype=np.int32)
    for h, z in enumerate(RAY_HEIGHTS):
        for k, off in enumerate(RAY_OFFSETS):
            vec = np.array([np.cos(yaw + off), np.sin(yaw + off), 0.0])
            r = mujoco.mj_ray(m, d, np.array([x, y, z]), vec, RAY_GEOMGROUP, 1, body, geom)
            if geom[0] >= 0 and r <= LENGTH:
                tags[h, k], dist[h, k] = tables[team, geom[0] + 1], r
    return tags, dist


def test_sensor_matches_casting_every_ray_at_both_heights():
    """The sensor recasts only the ball hits at the high height; check that is exact."""
    env = SoccerEnv()
    rng = np.random.default_rng(0)
    checked_ball = 0
    for episode in range(3):
        env.reset(seed=episode)
        for _ in range(150):
            act = {a: int(rng.integers(5 if "goalie" in a else 7)) for a in AGENTS}
            obs, *_ = env.step(act)
            if not env.agents:
                break
            for a in AGENTS:
                o = obs[a].reshape(2, N_ANGLES, RAY_WIDTH)
                tags, dist = reference_rays(env, a)
                np.testing.assert_array_equal(o[..., :DISTANCE].argmax(axis=2), tags)
                np.testing.assert_allclose(o[..., DISTANCE], dist / LENGTH, atol=1e-6)
                checked_ball += int((tags[LOW] == BALL).sum())
    assert checked_ball > 20  # the ball was seen often enough for the recast to matter
    assert WALL in (0, 1, 2, 3) and OPPONENT_GOAL != OWN_GOAL
