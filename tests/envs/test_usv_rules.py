"""USV duel: how episodes end, who succeeds, and the reward terms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from envs.usv import USVDuelEnv, make_scripted
from envs.usv.rewards import ATTACKER_TERMS, DEFENDER_TERMS
from tests.envs.test_usv import ATT, DEF, act, place

OUTCOMES = {"reached_target", "captured", "timeout", "out_of_bounds", "collision"}


def run_until_done(env: USVDuelEnv, actions: dict, limit: int = 1000) -> tuple:
    for _ in range(limit):
        out = env.step(actions)
        if not env.agents:
            return out
    raise AssertionError("episode did not end")


def last_step(config: dict, attacker: tuple, defender: tuple, actions: dict | None = None):
    env = USVDuelEnv(**config)
    env.reset(seed=0)
    place(env, attacker, defender)
    return run_until_done(env, actions or act())


def test_attacker_reaching_the_target_wins():
    _, rew, term, trunc, info = last_step({}, (40.0, 50.0, 0.0), (90.0, 90.0, 0.0))
    assert term == {ATT: True, DEF: True} and trunc == {ATT: False, DEF: False}
    assert info[ATT]["outcome"] == info[DEF]["outcome"] == "reached_target"
    assert info[ATT]["success"] is True and info[DEF]["success"] is False
    assert info[ATT]["reward_terms"]["win"] == 10.0 and info[DEF]["reward_terms"]["lose"] == -10.0


def test_defender_capturing_the_attacker_wins():
    # Head-on on the line y = 30, 12 m apart, closing at ~10 m/s.
    _, rew, term, _, info = last_step({}, (30.0, 30.0, 0.0), (42.0, 30.0, math.pi))
    assert term[ATT] and term[DEF]
    assert info[ATT]["outcome"] == "captured"
    assert info[DEF]["success"] is True and info[ATT]["success"] is False
    assert info[DEF]["reward_terms"]["win"] == 10.0 and info[ATT]["reward_terms"]["lose"] == -10.0


def test_leaving_the_arena_loses_and_the_other_boat_wins():
    _, rew, term, _, info = last_step({}, (3.0, 50.0, math.pi), (60.0, 60.0, 0.0))
    assert term[ATT] and info[ATT]["outcome"] == "out_of_bounds"
    assert info[ATT]["success"] is False and info[DEF]["success"] is True
    assert info[ATT]["reward_terms"]["out_of_bounds"] == -10.0
    assert info[DEF]["reward_terms"]["win"] == 10.0
    # The defender leaving: the attacker wins.
    _, _, _, _, info = last_step({}, (20.0, 20.0, 0.0), (97.0, 50.0, 0.0), act(d=(1.0, 0.0)))
    assert info[DEF]["outcome"] == "out_of_bounds" and info[ATT]["success"] is True


def test_collision_when_capture_radius_is_smaller_than_hull_contact():
    config = {"capture_radius": 1.0, "collision_distance": 2.0}
    _, _, term, _, info = last_step(config, (30.0, 30.0, 0.0), (42.0, 30.0, math.pi))
    assert term[ATT] and info[ATT]["outcome"] == "collision"
    assert info[ATT]["success"] is False and info[DEF]["success"] is False
    assert info[ATT]["reward_terms"]["collision"] == -10.0
    assert info[DEF]["reward_terms"]["collision"] == -10.0
    # With the default radii (capture 5 m >= contact 2 m) the same run is a capture.
    _, _, _, _, info = last_step({}, (30.0, 30.0, 0.0), (42.0, 30.0, math.pi))
    assert info[ATT]["outcome"] == "captured"


def test_step_limit_terminates_and_the_defender_wins():
    env = USVDuelEnv(max_steps=5)
    obs, _ = env.reset(seed=1)
    time_left = [obs[ATT][12]]
    for i in range(5):
        obs, rew, term, trunc, info = env.step(act(a=(-1.0, 1.0), d=(-1.0, -1.0)))
        assert ("outcome" in info[ATT]) == (i == 4)
        assert term == {ATT: i == 4, DEF: i == 4} and trunc == {ATT: False, DEF: False}
        assert obs[ATT][12] == obs[DEF][12]
        time_left.append(obs[ATT][12])
    # time_left = 1 - steps / max_steps: 1 at reset, 0 at the last step (float32)
    np.testing.assert_array_equal(time_left, np.float32([1.0, 0.8, 0.6, 0.4, 0.2, 0.0]))
    assert info[ATT]["outcome"] == "timeout"
    assert info[DEF]["reward_terms"]["win"] == 10.0 and info[ATT]["reward_terms"]["lose"] == -10.0
    assert info[DEF]["success"] is True and info[ATT]["success"] is False
    assert env.agents == []
    with pytest.raises(ValueError, match="reset"):
        env.step(act())


def distances(env: USVDuelEnv) -> tuple[float, float]:
    """d(attacker, target) and d(attacker, defender) in metres, from the state."""
    ax, ay, _, dx, dy, _ = env.data.qpos.tolist()
    return math.hypot(ax - 50.0, ay - 50.0), math.hypot(dx - ax, dy - ay)


def shaping_episode(seed: int, **config) -> tuple[np.ndarray, np.ndarray, np.ndarray, list, str]:
    """One episode of a seeded random attacker vs the scripted defender, with ``guard`` at
    0.1: the target_progress, closing and guard terms per step, the distances at every state
    s_0 .. s_T, and the outcome."""
    env = USVDuelEnv(reward_scales={"guard": 0.1}, **config)
    obs, _ = env.reset(seed=seed)
    defender = make_scripted(DEF)
    rng = np.random.default_rng(seed)
    progress, closing, guard, dist = [], [], [], [distances(env)]
    while env.agents:
        actions = {ATT: rng.uniform(-1, 1, 2).astype(np.float32), DEF: defender(obs[DEF])}
        obs, _, _, _, info = env.step(actions)
        progress.append(info[ATT]["reward_terms"]["target_progress"])
        closing.append(info[DEF]["reward_terms"]["closing"])
        guard.append(info[DEF]["reward_terms"]["guard"])
        dist.append(distances(env))
    return np.array(progress), np.array(closing), np.array(guard), dist, info[ATT]["outcome"]


# Seeded episodes that end in three ways: (seed, max_steps, outcome).
SHAPING_EPISODES = [(0, 1000, "out_of_bounds"), (2, 1000, "captured"), (2, 40, "timeout")]


@pytest.mark.parametrize(("seed", "max_steps", "outcome"), SHAPING_EPISODES)
def test_progress_terms_telescope_with_shaping_gamma_one(seed, max_steps, outcome):
    progress, closing, guard, dist, ended = shaping_episode(
        seed, shaping_gamma=1.0, max_steps=max_steps
    )
    (d_target_0, d_pair_0), (d_target_T, d_pair_T) = dist[0], dist[-1]
    assert ended == outcome and len(progress) > 10
    assert progress.sum() == pytest.approx(0.1 * (d_target_0 - d_target_T), abs=1e-6)
    assert closing.sum() == pytest.approx(0.1 * (d_pair_0 - d_pair_T), abs=1e-6)
    # guard: the attacker's progress turned, step for step (zero-sum shaping)
    assert guard.sum() == pytest.approx(0.1 * (d_target_T - d_target_0), abs=1e-6)
    np.testing.assert_allclose(guard, -progress, atol=1e-12)


@pytest.mark.parametrize(("seed", "max_steps", "outcome"), SHAPING_EPISODES)
def test_progress_terms_are_potential_based_for_the_shaping_gamma(seed, max_steps, outcome):
    gamma, scale = 0.9, 0.1
    progress, closing, guard, dist, ended = shaping_episode(
        seed, shaping_gamma=gamma, max_steps=max_steps
    )
    assert ended == outcome
    T = len(progress)
    discount = gamma ** np.arange(T)
    phi_target = [-scale * d for d, _ in dist]  # Phi(s_0) .. Phi(s_T)
    phi_pair = [-scale * d for _, d in dist]
    # sum_t gamma^t F_t = gamma^T Phi(s_T) - Phi(s_0), F_t = gamma Phi(s_t+1) - Phi(s_t)
    assert discount @ progress == pytest.approx(gamma**T * phi_target[-1] - phi_target[0], abs=1e-6)
    assert discount @ closing == pytest.approx(gamma**T * phi_pair[-1] - phi_pair[0], abs=1e-6)
    np.testing.assert_allclose(progress, gamma * np.array(phi_target[1:]) - phi_target[:-1])
    np.testing.assert_allclose(closing, gamma * np.array(phi_pair[1:]) - phi_pair[:-1])
    phi_guard = [scale * d for d, _ in dist]  # guard's potential: +scale * d(attacker, target)
    assert discount @ guard == pytest.approx(gamma**T * phi_guard[-1] - phi_guard[0], abs=1e-6)
    np.testing.assert_allclose(guard, gamma * np.array(phi_guard[1:]) - phi_guard[:-1])


def test_reward_terms_are_reported_every_step_and_sum_to_the_reward():
    env = USVDuelEnv()
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    steps = 0
    before = distances(env)
    while env.agents:
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        _, rew, _, _, info = env.step(actions)
        ax, ay, _, dx, dy, _ = env.data.qpos.tolist()
        terms_a, terms_d = info[ATT]["reward_terms"], info[DEF]["reward_terms"]
        assert tuple(terms_a) == ATTACKER_TERMS and tuple(terms_d) == DEFENDER_TERMS
        assert rew[ATT] == pytest.approx(sum(terms_a.values()), abs=1e-12)
        assert rew[DEF] == pytest.approx(sum(terms_d.values()), abs=1e-12)
        d_target = math.hypot(ax - 50.0, ay - 50.0)
        d_pair = math.hypot(dx - ax, dy - ay)
        assert terms_a["target_distance"] == pytest.approx(-1e-4 * d_target)
        assert terms_a["defender_proximity"] == pytest.approx(-0.01 / d_pair)
        assert terms_d["attacker_distance"] == pytest.approx(-1e-4 * d_pair)
        # potential-based with the default shaping_gamma 0.99: 0.1 * (d_before - 0.99 d_now)
        assert terms_a["target_progress"] == pytest.approx(0.1 * (before[0] - 0.99 * d_target))
        assert terms_d["closing"] == pytest.approx(0.1 * (before[1] - 0.99 * d_pair))
        assert terms_d["guard"] == 0.0  # off by default: env v1's rewards
        before = (d_target, d_pair)
        steps += 1
    assert steps > 1 and info[ATT]["outcome"] in OUTCOMES


def test_original_reward_scales_multiply_the_terms():
    config = {"reward_scales": "original"}
    _, _, _, _, info = last_step(config, (40.0, 50.0, 0.0), (90.0, 90.0, 0.0))
    assert info[ATT]["reward_terms"]["win"] == 1000.0
    assert info[DEF]["reward_terms"]["lose"] == -1000.0
    # At the last step d(attacker, target) <= 5 m, times the original scale 0.01.
    assert -0.05 <= info[ATT]["reward_terms"]["target_distance"] < 0.0
