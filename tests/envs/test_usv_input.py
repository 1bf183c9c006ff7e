"""USV duel: bad actions raise ValueError naming agent and problem, and change nothing."""

from __future__ import annotations

import numpy as np
import pytest

from envs.usv import USVDuelEnv
from tests.envs.test_usv import ATT, DEF, act


def snapshot(env: USVDuelEnv) -> tuple:
    d = env.data
    return (
        d.qpos.copy(),
        d.qvel.copy(),
        d.ctrl.copy(),
        d.time,
        env._steps,
        list(env.agents),
        env._rng.bit_generator.state,
    )


def assert_same(a: tuple, b: tuple) -> None:
    for x, y in zip(a, b, strict=True):
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, y)
        else:
            assert x == y


BAD = [
    (np.zeros(3, np.float32), "shape"),
    (np.zeros((1, 2), np.float32), "shape"),
    ([0.5], "shape"),
    (np.array([np.nan, 0.0], np.float32), "finite"),
    (np.array([0.0, np.inf], np.float32), "finite"),
    ([-np.inf, 0.0], "finite"),
    (["fast", "left"], "numeric"),
]


@pytest.mark.parametrize("agent", [ATT, DEF])
@pytest.mark.parametrize(("bad", "problem"), BAD)
def test_bad_action_raises_naming_agent_and_leaves_state_unchanged(agent, bad, problem):
    env = USVDuelEnv()
    env.reset(seed=0)
    env.step(act())  # a state with motion and non-zero ctrl
    before = snapshot(env)
    actions = act(a=(0.3, -0.2), d=(0.7, 0.4))
    actions[agent] = bad
    with pytest.raises(ValueError, match=agent) as err:
        env.step(actions)
    assert problem in str(err.value)
    assert_same(before, snapshot(env))
    # The env goes on exactly as one that never saw the bad call.
    twin = USVDuelEnv()
    twin.reset(seed=0)
    twin.step(act())
    good = act(a=(0.3, -0.2), d=(0.7, 0.4))
    obs1, rew1, *_ = env.step(good)
    obs2, rew2, *_ = twin.step(good)
    assert np.array_equal(obs1[ATT], obs2[ATT]) and rew1 == rew2


def test_unknown_or_missing_agent_raises_and_leaves_state_unchanged():
    env = USVDuelEnv()
    env.reset(seed=0)
    before = snapshot(env)
    actions = {**act(), "ghost": np.zeros(2, np.float32)}
    with pytest.raises(ValueError, match="ghost") as err:
        env.step(actions)
    assert "unknown agent" in str(err.value)
    with pytest.raises(ValueError, match=DEF) as err:
        env.step({ATT: np.zeros(2, np.float32)})
    assert "no action" in str(err.value)
    with pytest.raises(ValueError, match="ghost"):  # unknown reported before missing
        env.step({ATT: np.zeros(2, np.float32), "ghost": np.zeros(2, np.float32)})
    assert_same(before, snapshot(env))


def test_out_of_range_finite_actions_are_clipped():
    wild = {ATT: np.array([7.0, -3.0], np.float32), DEF: np.array([-5.0, 2.5], np.float32)}
    tame = {a: np.clip(v, -1.0, 1.0) for a, v in wild.items()}  # the action space's bounds
    results = []
    for actions in (wild, tame):
        env = USVDuelEnv()
        env.reset(seed=4)
        for _ in range(20):
            obs, rew, *_ = env.step(actions)
        results.append((obs, rew, env.data.qpos.copy()))
    (obs1, rew1, q1), (obs2, rew2, q2) = results
    assert np.array_equal(q1, q2) and rew1 == rew2
    assert np.array_equal(obs1[ATT], obs2[ATT]) and np.array_equal(obs1[DEF], obs2[DEF])


def test_lists_and_float64_arrays_are_accepted():
    env = USVDuelEnv()
    env.reset(seed=0)
    env.step({ATT: [1.0, 0.0], DEF: np.array([1.0, 0.0])})
    assert env.agents == [ATT, DEF]
