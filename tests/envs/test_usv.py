"""USV duel: PettingZoo API, version, determinism, spaces, spawns, observation slots, config."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import envs
import envs.usv
from envs.usv import USVConfig, USVDuelEnv, make_scripted
from envs.usv.env import OBS_SLOTS, POS_SCALE, VEL_SCALE

ATT, DEF = "attacker", "defender"


def place(env: USVDuelEnv, attacker: tuple, defender: tuple) -> None:
    """Put the boats at (x, y, yaw) with zero velocity (after a reset)."""
    env.data.qpos[:] = (*attacker, *defender)
    env.data.qvel[:] = 0.0
    mujoco.mj_forward(env.model, env.data)


def act(a: tuple = (1.0, 0.0), d: tuple = (1.0, 0.0)) -> dict[str, np.ndarray]:
    return {ATT: np.array(a, np.float32), DEF: np.array(d, np.float32)}


def test_parallel_api_test_passes():
    parallel_api_test(USVDuelEnv(), num_cycles=1000)


def test_parallel_seed_test_passes():
    parallel_seed_test(lambda: USVDuelEnv())


def test_env_is_version_1_in_its_name_metadata_and_module():
    assert envs.usv.VERSION == 1 and "VERSION" in envs.usv.__all__
    assert USVDuelEnv.metadata["name"] == "usv_duel_v1"
    assert USVDuelEnv.metadata["version"] == 1
    env = envs.make("usv", frame_skip=2)  # __init__ rewrites render_fps: version stays
    assert (env.metadata["name"], env.metadata["version"], env.metadata["render_fps"]) == (
        "usv_duel_v1",
        1,
        25,
    )


def test_registry_builds_the_env_and_scripted_players():
    env = envs.make("usv", obs_range=20.0)
    assert isinstance(env, USVDuelEnv) and env.config.obs_range == 20.0
    assert callable(envs.scripted("usv", "defender"))


def test_agents_kinds_teams_and_spaces():
    env = USVDuelEnv()
    assert env.possible_agents == [ATT, DEF]
    assert [env.agent_kind(a) for a in env.possible_agents] == [ATT, DEF]
    assert [env.agent_team(a) for a in env.possible_agents] == ["", ""]
    for a in env.possible_agents:
        space = env.action_space(a)
        assert space.shape == (2,) and space.dtype == np.float32
        assert np.all(space.low == -1.0) and np.all(space.high == 1.0)
        obs_space = env.observation_space(a)
        assert obs_space.shape == (13,) and obs_space.dtype == np.float32
        assert (obs_space.low[12], obs_space.high[12]) == (0.0, 1.0)  # time_left
        assert (obs_space.low[6], obs_space.low[7], obs_space.high[7]) == (0.0, 0.0, 1.0)
    assert len(OBS_SLOTS) == 13 and OBS_SLOTS[12] == "time_left"
    with pytest.raises(ValueError, match="ghost"):
        env.agent_kind("ghost")


def test_same_seed_same_actions_identical_bit_for_bit():
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1.5, 1.5, (600, 2, 2)).astype(np.float32)

    def rollout() -> tuple[list, list]:
        env = USVDuelEnv()
        obs, _ = env.reset(seed=123)
        seen, rewards = [obs[ATT], obs[DEF]], []
        for step in actions:
            obs, rew, _, _, _ = env.step({ATT: step[0], DEF: step[1]})
            seen += [obs[ATT], obs[DEF]]
            rewards.append((rew[ATT], rew[DEF]))
            if not env.agents:
                obs, _ = env.reset()
                seen += [obs[ATT], obs[DEF]]
        return seen, rewards

    obs1, rew1 = rollout()
    obs2, rew2 = rollout()
    assert len(obs1) == len(obs2) > 1200
    assert all(np.array_equal(a, b) for a, b in zip(obs1, obs2, strict=True))
    assert rew1 == rew2  # python floats compared exactly


def test_reset_without_seed_continues_the_stream_and_seed_restarts_it():
    env = USVDuelEnv()
    first = env.reset(seed=5)[0][ATT]
    second = env.reset()[0][ATT]
    again = env.reset(seed=5)[0][ATT]
    assert not np.array_equal(first, second)
    assert np.array_equal(first, again)


def _in(v: float, lo: float, hi: float) -> bool:
    return lo <= v < hi


def test_spawns_follow_the_spec_areas_with_zero_velocity():
    env = USVDuelEnv()
    yaws = []
    for seed in range(300):
        env.reset(seed=seed)
        ax, ay, ayaw, dx, dy, dyaw = env.data.qpos.tolist()
        ring = lambda p: _in(p, 15, 20) or _in(p, 80, 85)  # noqa: E731
        strip = lambda p: _in(p, 35, 40) or _in(p, 60, 65)  # noqa: E731
        assert (ring(ax) and _in(ay, 15, 85)) or (ring(ay) and _in(ax, 15, 85))
        assert (strip(dx) and _in(dy, 35, 65)) or (strip(dy) and _in(dx, 35, 65))
        assert np.all(env.data.qvel == 0.0)
        yaws += [ayaw, dyaw]
    assert min(yaws) < -3.0 and max(yaws) > 3.0  # yaw uniform over (-pi, pi)


def test_observation_slots_match_the_state():
    env = USVDuelEnv(obs_range=30.0)
    env.reset(seed=0)
    place(env, (30.0, 40.0, 0.3), (45.0, 60.0, -2.0))
    env.data.qvel[:] = (1.0, -2.0, 0.0, 3.0, 0.5, 0.0)
    obs_a, obs_d, _ = env._observe()
    d_pair = math.hypot(15.0, 20.0)  # 25 m: visible

    def own_frame(x, y, yaw):  # world vector -> (forward, port) of a boat heading ``yaw``
        return (x * math.cos(yaw) + y * math.sin(yaw), y * math.cos(yaw) - x * math.sin(yaw))

    tf, tl = own_frame(50 - 30, 50 - 40, 0.3)
    vf, vl = own_frame(1.0, -2.0, 0.3)
    ef, el = own_frame(15.0, 20.0, 0.3)
    evf, evl = own_frame(2.0, 2.5, 0.3)
    expect_a = [
        tf / POS_SCALE, tl / POS_SCALE, math.cos(0.3), math.sin(0.3),
        vf / VEL_SCALE, vl / VEL_SCALE, math.hypot(20, 10) / POS_SCALE, 1.0,
        ef / POS_SCALE, el / POS_SCALE, evf / VEL_SCALE, evl / VEL_SCALE,
        1.0,  # time_left: 1 after a reset
    ]  # fmt: skip
    np.testing.assert_allclose(obs_a, expect_a, rtol=1e-6, atol=1e-6)
    df, dl = own_frame(-15.0, -20.0, -2.0)
    dvf, dvl = own_frame(-2.0, -2.5, -2.0)
    expect_d = [1.0, df / POS_SCALE, dl / POS_SCALE, dvf / VEL_SCALE, dvl / VEL_SCALE, 1.0]
    np.testing.assert_allclose(obs_d[7:], expect_d, rtol=1e-6, atol=1e-6)
    # the world frame comes back from the observation alone (what the scripted players use)
    from envs.usv.scripted import world_frame

    w = world_frame(obs_a)
    assert len(w) == 12  # slots 0..11: time_left is not the scripted players' business
    np.testing.assert_allclose(w[:2], [(30 - 50) / POS_SCALE, (40 - 50) / POS_SCALE], atol=1e-6)
    np.testing.assert_allclose(w[4:6], [1.0 / VEL_SCALE, -2.0 / VEL_SCALE], atol=1e-6)
    np.testing.assert_allclose(w[8:], [0.3, 0.4, 0.4, 0.5], atol=1e-6)
    assert obs_d[6] == pytest.approx(math.hypot(5, 10) / POS_SCALE, rel=1e-6)
    assert d_pair < env.config.obs_range

    far = USVDuelEnv(obs_range=20.0)
    far.reset(seed=0)
    place(far, (30.0, 40.0, 0.3), (45.0, 60.0, -2.0))
    obs_a, obs_d, _ = far._observe()
    assert obs_a[7] == 0.0 and np.all(obs_a[8:12] == 0.0) and np.all(obs_d[7:12] == 0.0)
    assert obs_a[12] == obs_d[12] == 1.0


def test_observations_are_in_their_space_over_episodes():
    env = USVDuelEnv()
    att, dfd = make_scripted(ATT), make_scripted(DEF)
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        while env.agents:
            for a in (ATT, DEF):
                assert env.observation_space(a).contains(obs[a]), (a, obs[a])
            obs, *_ = env.step({ATT: att(obs[ATT]), DEF: dfd(obs[DEF])})


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("max_steps", 0),
        ("max_steps", 10.5),
        ("frame_skip", True),
        ("timestep", float("nan")),
        ("obs_range", -1.0),
        ("attacker_max_thrust", float("inf")),
        ("defender_max_thrust", "fast"),
        ("min_throttle", 1.5),
        ("max_rudder_deg", 120.0),
        ("capture_radius", 0.0),
        ("render_width", 2000),
        ("shaping_gamma", 0.0),
        ("shaping_gamma", 1.01),
        ("shaping_gamma", float("nan")),
        ("shaping_gamma", "0.99"),
    ],
)
def test_bad_config_values_raise_naming_the_field(key, value):
    with pytest.raises(ValueError, match=key):
        USVDuelEnv(**{key: value})


def test_unknown_config_keys_and_reward_terms_raise():
    with pytest.raises(ValueError, match="max_stepz"):
        USVDuelEnv(max_stepz=10)
    with pytest.raises(ValueError, match="reward_scales.bonus"):
        USVDuelEnv(reward_scales={"bonus": 1.0})
    with pytest.raises(ValueError, match="reward_scales.win"):
        USVDuelEnv(reward_scales={"win": -1.0})
    with pytest.raises(ValueError, match="render_mode"):
        USVDuelEnv(render_mode="human")


def test_config_overrides_reach_the_simulation():
    assert USVDuelEnv().config.shaping_gamma == 0.99  # the learner's default ppo.gamma
    env = USVDuelEnv(frame_skip=3, timestep=0.01, max_steps=7, reward_scales={"win": 2.0})
    assert env.model.opt.timestep == 0.01
    assert env.config.reward_scales.win == 2.0 and env.config.reward_scales.lose == 10.0
    env.reset(seed=0)
    env.step(act())
    assert env.data.time == pytest.approx(0.03)
    original = USVConfig.from_kwargs(reward_scales="original").reward_scales
    assert (original.win, original.target_distance, original.attacker_distance) == (
        1000.0,
        0.01,
        0.1,
    )
