"""USV duel: the scripted players are a fair match, and beat a random attacker."""

from __future__ import annotations

import numpy as np
import pytest

from envs.usv import USVDuelEnv, make_scripted
from tests.envs.test_usv import ATT, DEF


def attacker_success_rate(attacker, episodes: int, seed0: int = 0) -> tuple[float, dict]:
    env = USVDuelEnv()
    defender = make_scripted(DEF)
    wins, outcomes = 0, {}
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed0 + ep)
        attacker.reset(seed=seed0 + ep)
        defender.reset(seed=seed0 + ep)
        while env.agents:
            obs, _, _, _, info = env.step({ATT: attacker(obs[ATT]), DEF: defender(obs[DEF])})
        wins += info[ATT]["success"]
        outcomes[info[ATT]["outcome"]] = outcomes.get(info[ATT]["outcome"], 0) + 1
    return wins / episodes, outcomes


def test_scripted_players_return_float32_actions_in_the_action_space():
    env = USVDuelEnv()
    obs, _ = env.reset(seed=0)
    for agent in (ATT, DEF):
        for style in ("heuristic", "random"):
            policy = make_scripted(agent, style=style)
            policy.reset(seed=1)
            action = policy(obs[agent])
            assert action.dtype == np.float32 and action.shape == (2,)
            assert env.action_space(agent).contains(action)
    with pytest.raises(ValueError, match="ghost"):
        make_scripted("ghost")
    with pytest.raises(ValueError, match="defender"):
        make_scripted(DEF, lead_factor=2.0)


def test_scripted_attacker_vs_scripted_defender_is_a_fair_match():
    rate, outcomes = attacker_success_rate(make_scripted(ATT), episodes=200)
    print(f"scripted attacker vs scripted defender, 200 episodes: {rate:.1%} {outcomes}")
    assert 0.20 <= rate <= 0.80


def test_random_attacker_rarely_beats_the_scripted_defender():
    rate, outcomes = attacker_success_rate(make_scripted(ATT, style="random", seed=0), 200)
    print(f"random attacker vs scripted defender, 200 episodes: {rate:.1%} {outcomes}")
    assert rate <= 0.05


def test_evading_beats_driving_straight_at_the_target():
    straight = make_scripted(ATT, dodge_distance=0.0)
    rate_straight, _ = attacker_success_rate(straight, episodes=200)
    rate_evade, _ = attacker_success_rate(make_scripted(ATT), episodes=200)
    print(f"attacker success: straight {rate_straight:.1%}, evading {rate_evade:.1%}")
    assert rate_evade > rate_straight


def test_scripted_players_read_slots_0_to_11_and_ignore_time_left():
    env = USVDuelEnv(obs_range=float("inf"))  # the enemy in sight: every slot is used
    obs, _ = env.reset(seed=3)
    for _ in range(20):
        obs, *_ = env.step({ATT: np.array((1.0, 0.3), np.float32), DEF: np.ones(2, np.float32)})
    for agent in (ATT, DEF):
        assert obs[agent].shape == (13,) and obs[agent][7] == 1.0
        assert obs[agent][12] == np.float32(1.0 - 20 / 1000)
        late = obs[agent].copy()
        late[12] = 0.0
        policy = make_scripted(agent)
        assert np.array_equal(policy(obs[agent]), policy(late))
        assert policy(obs[agent])[0] == 1.0  # full throttle: the same thrust in v0 and v1
