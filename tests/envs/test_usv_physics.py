"""USV duel physics against MuJoCo's inertia-based fluid model, with numbers.

MuJoCo's inertia model (docs: Computation > Fluid forces > Inertia model) replaces each body
by the uniform box of the same mass m and principal inertias I; its half-sizes are

    r_i = sqrt(3 (I_j + I_k - I_i) / (2 m))      (i, j, k a permutation of x, y, z)

and in the body frame, with fluid density rho and viscosity beta, it applies

    f_i = -2 rho r_j r_k |v_i| v_i  -  6 pi beta r_eq v_i,       r_eq = (r_x + r_y + r_z) / 3.

Moving straight ahead (v_y = 0, no yaw) under thrust T along the hull, the steady speed v
solves T = 2 rho r_y r_z v^2 + 6 pi beta r_eq v (a quadratic in v).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from envs.usv import USVDuelEnv
from envs.usv.env import throttle as throttle_of
from tests.envs.test_usv import ATT, DEF, act, place


def equivalent_box_half_sizes(env: USVDuelEnv, body: str) -> np.ndarray:
    m = env.model.body(body).mass[0]
    ix, iy, iz = env.model.body(body).inertia
    return np.sqrt(3.0 * np.array([iy + iz - ix, ix + iz - iy, ix + iy - iz]) / (2.0 * m))


def predicted_steady_speed(env: USVDuelEnv, thrust: float) -> float:
    rho, beta = env.model.opt.density, env.model.opt.viscosity
    rx, ry, rz = equivalent_box_half_sizes(env, ATT)
    a = 2.0 * rho * ry * rz  # quadratic drag coefficient
    b = 6.0 * math.pi * beta * (rx + ry + rz) / 3.0  # Stokes drag coefficient
    return (-b + math.sqrt(b * b + 4.0 * a * thrust)) / (2.0 * a)


def forward_speed(env: USVDuelEnv, agent: str) -> float:
    mujoco.mj_forward(env.model, env.data)  # sensors of the current state
    return float(env.data.sensor(f"{agent}_velocity").data[0])  # velocimeter, hull frame


def test_water_drag_model_is_the_one_the_prediction_uses():
    env = USVDuelEnv()
    assert env.model.opt.density == 1000.0 and env.model.opt.viscosity == 0.0009
    np.testing.assert_allclose(equivalent_box_half_sizes(env, ATT), [4.0, 0.8, 0.25], rtol=1e-6)
    env.reset(seed=0)
    place(env, (20.0, 20.0, 0.0), (80.0, 80.0, 0.0))
    env.data.qvel[0] = 3.0  # 3 m/s ahead: passive force = -(a v^2 + b v)
    mujoco.mj_forward(env.model, env.data)
    rho, beta = 1000.0, 0.0009
    expected = 2 * rho * 0.8 * 0.25 * 9.0 + 6 * math.pi * beta * (5.05 / 3) * 3.0
    assert env.data.qfrc_passive[0] == pytest.approx(-expected, rel=1e-6)


@pytest.mark.parametrize(("a0", "throttle"), [(1.0, 1.0), (-0.25, 0.5)])
def test_full_throttle_reaches_the_predicted_steady_speed_and_never_reverses(a0, throttle):
    env = USVDuelEnv()
    assert throttle_of(a0, env.config.min_throttle) == throttle  # 0.2 + 0.8 * 0.375 = 0.5
    env.reset(seed=0)
    place(env, (5.0, 5.0, 0.0), (80.0, 80.0, 0.0))  # east along y = 5, far from everything
    speeds = []
    for _ in range(100):  # 10 s, ~50 m
        env.step(act(a=(a0, 0.0), d=(-1.0, 1.0)))
        speeds.append(forward_speed(env, ATT))
    predicted = predicted_steady_speed(env, throttle * env.config.attacker_max_thrust)
    measured = float(np.mean(speeds[-10:]))
    print(
        f"throttle {throttle}: steady speed predicted {predicted:.4f} m/s, measured {measured:.4f}"
    )
    assert measured == pytest.approx(predicted, rel=0.10)
    assert abs(measured - predicted) / predicted < 0.01  # in fact it agrees to 1 %
    assert min(speeds) >= 0.0 and np.all(np.diff(speeds) >= -1e-9)  # accelerates, no reverse
    assert env.data.qpos[1] == pytest.approx(5.0) and env.agents  # straight, still running


def test_forward_speed_never_negative_under_random_actions():
    env = USVDuelEnv()
    rng = np.random.default_rng(1)
    lowest = math.inf
    for seed in range(30):
        env.reset(seed=seed)
        while env.agents:
            env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
            lowest = min(lowest, forward_speed(env, ATT), forward_speed(env, DEF))
    assert lowest >= 0.0


def test_full_rudder_turns_in_a_bounded_circle():
    env = USVDuelEnv()
    env.reset(seed=0)
    place(env, (25.0, 25.0, 0.0), (80.0, 80.0, 0.0))
    yaw, xy = [], []
    for _ in range(200):  # 20 s
        env.step(act(a=(1.0, 1.0), d=(-1.0, -1.0)))
        yaw.append(env.data.qpos[2])
        xy.append(env.data.qpos[:2].copy())
    xy = np.array(xy[50:])  # after the turn has settled
    # Least-squares circle: x^2 + y^2 = 2 c_x x + 2 c_y y + k.
    lhs = np.column_stack([2 * xy, np.ones(len(xy))])
    (cx, cy, _), *_ = np.linalg.lstsq(lhs, (xy**2).sum(axis=1), rcond=None)
    radius = np.linalg.norm(xy - (cx, cy), axis=1)
    print(
        f"full rudder: heading change {math.degrees(yaw[-1]):.0f} deg, radius {radius.mean():.2f} m"
    )
    assert math.degrees(yaw[-1] - yaw[0]) > 360.0  # positive rudder turns to port
    assert np.all(np.diff(yaw) > 0.0)
    assert radius.max() < 10.0 and radius.max() - radius.min() < 0.1  # a circle, ~7 m
    assert env.agents  # never left the arena or reached the target


def test_throttle_maps_the_whole_action_range_strictly_increasing():
    a0 = np.linspace(-1.0, 1.0, 201)
    thr = np.array([throttle_of(a, 0.2) for a in a0])
    assert thr[0] == 0.2 and thr[-1] == 1.0 and throttle_of(0.0, 0.2) == pytest.approx(0.6)
    assert np.all(np.diff(thr) > 0.0)
    np.testing.assert_allclose(np.diff(thr), 0.8 / 200, rtol=1e-9)  # linear, slope 0.4
    assert (throttle_of(-7.0, 0.2), throttle_of(3.0, 0.2)) == (0.2, 1.0)  # clipped first
    assert (throttle_of(-1.0, 0.0), throttle_of(0.0, 0.0), throttle_of(1.0, 1.0)) == (0.0, 0.5, 1.0)
    # An untrained Gaussian policy (mean 0, sigma 0.6): the share of throttle samples that act
    # alike (the floor) is P(a0 <= -1) = 4.8 %; v0's clamp(a0, 0.2, 1) had P(a0 <= 0.2) = 63 %.
    samples = np.random.default_rng(0).normal(0.0, 0.6, 100_000)
    v1 = np.array([throttle_of(a, 0.2) for a in samples])
    assert np.mean(v1 == 0.2) == pytest.approx(0.0478, abs=0.003)
    assert np.mean(np.maximum(samples, 0.2) == 0.2) == pytest.approx(0.6306, abs=0.005)


def test_throttle_sweep_gives_strictly_increasing_thrust_in_ctrl():
    env = USVDuelEnv()
    thrust = {ATT: [], DEF: []}
    for a0 in np.linspace(-1.0, 1.0, 21):
        env.reset(seed=0)
        env.step(act(a=(a0, 0.0), d=(-a0, 0.5)))
        ctrl = env.data.ctrl.tolist()  # [a_surge, a_sway, d_surge, d_sway]
        assert ctrl[1] == 0.0  # no rudder: all thrust along the hull
        thrust[ATT].append(ctrl[0] / env.config.attacker_max_thrust)
        thrust[DEF].append(math.hypot(ctrl[2], ctrl[3]) / env.config.defender_max_thrust)
    att, dfd = np.array(thrust[ATT]), np.array(thrust[DEF])[::-1]  # defender swept downwards
    expected = 0.2 + 0.8 * np.linspace(0.0, 1.0, 21)
    np.testing.assert_allclose(att, expected, rtol=1e-6)
    np.testing.assert_allclose(dfd, expected, rtol=1e-6)
    assert att[0] == pytest.approx(0.2) and att[-1] == 1.0 and np.all(np.diff(att) > 0.0)
