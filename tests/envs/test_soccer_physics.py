"""Soccer physics with numbers: the ball rolls out, moves push players in their frame,
and a touch kicks the ball along the contact direction."""

from __future__ import annotations

import numpy as np
import pytest

from envs.soccer import AGENTS, SoccerEnv

NOOP = dict.fromkeys(AGENTS, 0)
# goalie actions
G_FORWARD, G_BACK, G_RIGHT, G_LEFT = 1, 2, 3, 4
# striker actions
S_FORWARD, S_BACK, S_TURN_LEFT, S_TURN_RIGHT, S_LEFT, S_RIGHT = 1, 2, 3, 4, 5, 6


def open_pitch() -> SoccerEnv:
    """Players parked along the side walls, out of the way of the middle of the pitch."""
    env = SoccerEnv()
    env.reset(seed=0)
    for a, (x, y, yaw) in zip(
        AGENTS, [(-12, 8.5, 0.0), (-4, 8.5, 0.0), (12, -8.5, np.pi), (4, -8.5, np.pi)], strict=True
    ):
        env.place(a, x, y, yaw)
    return env


def pose(env: SoccerEnv, agent: str) -> np.ndarray:
    i = AGENTS.index(agent)
    q = env.data.qpos
    return np.array([q[env._qpos_x[i]], q[env._qpos_y[i]], q[env._qpos_yaw[i]]])


def ball_state(env: SoccerEnv) -> tuple[np.ndarray, float]:
    q, v = env.data.qpos, env.data.qvel
    dof = env.model.jnt_dofadr[env.model.joint("ball_x").id]
    pos = np.array([q[env._ball_qpos], q[env._ball_qpos_y]])
    return pos, float(np.hypot(v[dof], v[dof + 1]))


def test_rolling_ball_slows_down_and_stops():
    env = open_pitch()
    env.place("ball", -6.0, 0.0, velocity=(6.0, 0.0))
    speeds, xs = [], []
    for _ in range(int(15.0 / env.dt)):  # 15 s
        env.step(NOOP)
        pos, speed = ball_state(env)
        speeds.append(speed)
        xs.append(pos[0])
    speeds = np.array(speeds)
    assert np.all(np.diff(speeds) <= 0.0)  # never speeds up
    stop = int(np.argmax(speeds < 0.05))
    assert speeds[stop] < 0.05 and stop * env.dt < 12.0  # under 5 cm/s within 12 s
    assert speeds[-1] < 0.01
    # damping 0.1 on a 0.2 kg ball: time constant 2 s, so it rolls about 6 * 2 = 12 m
    assert xs[-1] - (-6.0) == pytest.approx(12.0, abs=0.5)
    assert abs(ball_state(env)[0][1]) < 1e-9  # straight on


def test_striker_pushed_forward_moves_forward_in_its_own_frame():
    for yaw in (0.0, np.pi / 2, -2.5):
        env = open_pitch()
        env.place("blue_striker", -5.0, 0.0, yaw)
        start = pose(env, "blue_striker")
        for _ in range(int(1.0 / env.dt)):  # 1 s
            env.step({**NOOP, "blue_striker": S_FORWARD})
        moved = pose(env, "blue_striker")[:2] - start[:2]
        heading = np.array([np.cos(yaw), np.sin(yaw)])
        assert moved @ heading > 2.0  # about 3 m in the first second (top speed ~4 m/s)
        assert abs(moved @ np.array([-heading[1], heading[0]])) < 0.05  # no drift sideways


def test_striker_back_strafe_and_turn():
    env = open_pitch()
    env.place("blue_striker", -5.0, 0.0, 0.0)
    moves = {S_BACK: (-1, 0, 0), S_LEFT: (0, 1, 0), S_RIGHT: (0, -1, 0)}
    for action, (dx, dy, _) in moves.items():
        start = pose(env, "blue_striker")
        for _ in range(10):
            env.step({**NOOP, "blue_striker": action})
        d = pose(env, "blue_striker") - start
        assert d[0] * dx + d[1] * dy > 0.2
    for action, sign in ((S_TURN_LEFT, 1.0), (S_TURN_RIGHT, -1.0)):
        env = open_pitch()
        env.place("blue_striker", -5.0, 0.0, 0.0)
        start = pose(env, "blue_striker")
        for _ in range(10):
            env.step({**NOOP, "blue_striker": action})
        assert sign * (pose(env, "blue_striker")[2] - start[2]) > 0.3  # radians in 0.5 s


@pytest.mark.parametrize("agent, left", [("blue_goalie", 1.0), ("red_goalie", -1.0)])
def test_goalie_moves_in_its_frame_and_keeps_facing_the_pitch(agent, left):
    env = open_pitch()
    x = -14.0 if agent.startswith("blue") else 14.0
    yaw = 0.0 if agent.startswith("blue") else np.pi
    env.place(agent, x, 0.0, yaw)
    for _ in range(10):
        env.step({**NOOP, agent: G_LEFT})
    p = pose(env, agent)
    assert left * p[1] > 0.5  # "left" is +y for blue (facing +x), -y for red
    assert abs(p[2] - yaw) < 0.05
    for _ in range(10):
        env.step({**NOOP, agent: G_FORWARD})
    assert (pose(env, agent)[0] - p[0]) * np.cos(yaw) > 0.5


def test_running_into_the_ball_kicks_it_along_the_contact_direction():
    env = open_pitch()
    env.place("blue_striker", -6.0, 0.0, 0.0)
    env.place("ball", -3.0, 0.0)
    top_ball, player_at_contact = 0.0, None
    for _ in range(30):
        prev = pose(env, "blue_striker")[0]
        env.step({**NOOP, "blue_striker": S_FORWARD})
        _, speed = ball_state(env)
        if player_at_contact is None and speed > 0.1:
            player_at_contact = (pose(env, "blue_striker")[0] - prev) / env.dt
        top_ball = max(top_ball, speed)
    pos, _ = ball_state(env)
    assert player_at_contact is not None
    assert top_ball > 1.2 * player_at_contact  # a kick, not just a push
    assert pos[0] > 0.0 and abs(pos[1]) < 0.05  # off along the line of contact (+x)
    # a glancing touch sends it off sideways: hit the ball with the player's left side
    env = open_pitch()
    env.place("blue_striker", -6.0, 0.0, 0.0)
    env.place("ball", -6.0, 2.0)
    for _ in range(20):
        env.step({**NOOP, "blue_striker": S_LEFT})
    pos, _ = ball_state(env)
    assert pos[1] > 3.0 and abs(pos[0] + 6.0) < 0.3


def test_ball_bounces_off_walls_and_stays_on_the_pitch():
    env = open_pitch()
    env.place("ball", 0.0, 0.0, velocity=(0.0, 9.0))  # straight at the north wall
    ys = []
    for _ in range(40):
        env.step(NOOP)
        ys.append(ball_state(env)[0][1])
    assert max(ys) < 10.0 - 0.35 + 0.05  # the wall stops it
    assert ys[-1] < max(ys) - 1.0  # and it came back
