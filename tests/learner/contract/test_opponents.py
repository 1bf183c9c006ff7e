"""The scripted-opponent pool: who plays scripted, and that nobody trains on it."""

import functools

import pytest

import envs
from learner.algo.factory import make_algorithm
from learner.algo.selector import select
from learner.contract.config import ConfigError, SelectorConfig, TrainConfig
from learner.contract.problem import build_problem
from learner.contract.runner import SceneRunner
from learner.contract.stats import SCRIPTED, round_stats
from learner.service.validate import Rejected, validate_episode


def _runner(fraction):
    cfg = TrainConfig.from_dict({"env": "usv", "ppo": {"hidden": 16}})
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    runner = SceneRunner(
        envs.make("usv", max_steps=60),
        problem.mapping,
        0,
        5,
        scripted_opponents=fraction,
        scripted_factory=functools.partial(envs.scripted, "usv"),
    )
    runner.set_weights(algo.actor_weights(), 0)
    return runner, problem


def test_pool_fraction_and_records():
    runner, problem = _runner(0.5)
    episodes = [runner.run_episode() for _ in range(40)]
    scripted = [
        [a for a, t in ep.trajectories.items() if t.policy_id == SCRIPTED] for ep in episodes
    ]
    assert all(len(s) <= 1 for s in scripted)
    n = sum(len(s) == 1 for s in scripted)
    assert 10 <= n <= 30  # binomial(40, 0.5): 10..30 holds with p > 0.999
    assert {s[0] for s in scripted if s} == {"attacker", "defender"}
    # the same seeds draw the same opponents
    again, _ = _runner(0.5)
    assert [
        [a for a, t in again.run_episode().trajectories.items() if t.policy_id == SCRIPTED]
        for _ in range(40)
    ] == scripted

    kinds = {pid: spec.kind for pid, spec in problem.specs.items()}
    chosen, counts = select(episodes, kinds, SelectorConfig())
    assert all(s.trajectory.policy_id != SCRIPTED for v in chosen.values() for s in v)
    assert counts["attacker"].own_trajs == sum("attacker" not in s for s in scripted)
    stats = round_stats(episodes)
    assert stats["charts/scripted_episodes"] == n
    assert stats["attacker/charts/episodes"] == 40 - sum(s == ["attacker"] for s in scripted)
    assert "attacker/charts/success_rate_vs_scripted" in stats

    ep = next(e for e, s in zip(episodes, scripted, strict=True) if s)
    with pytest.raises(Rejected) as err:
        validate_episode(ep, problem.specs, problem.mapping, 0)
    assert err.value.reason == "unknown_policy"
    validate_episode(ep, problem.specs, problem.mapping, 0, allow_scripted=True)
    for traj in ep.trajectories.values():
        traj.policy_id = SCRIPTED
    with pytest.raises(Rejected) as err:
        validate_episode(ep, problem.specs, problem.mapping, 0, allow_scripted=True)
    assert err.value.reason == "no_learner"


def test_no_pool_by_default():
    runner, _ = _runner(0.0)
    for _ in range(10):
        assert all(t.policy_id != SCRIPTED for t in runner.run_episode().trajectories.values())


@pytest.mark.parametrize(
    "data, field",
    [
        ({"scripted_opponents": 1.5}, "scripted_opponents"),
        ({"scripted_opponents": 0.5, "algo": "maddpg"}, "scripted_opponents"),
        ({"scripted_opponents": 0.5, "env": "gym:CartPole-v1"}, "scripted_opponents"),
    ],
)
def test_pool_config_errors(data, field):
    with pytest.raises(ConfigError) as err:
        TrainConfig.from_dict(data)
    assert str(err.value).startswith(field)


def test_pool_per_agent_scripts_only_that_agent():
    """{attacker: 0.5}: the attacker is scripted in about half of the episodes, the
    defender never, and the same seeds draw the same seats."""
    runner, _ = _runner({"attacker": 0.5})
    scripted = [
        [a for a, t in runner.run_episode().trajectories.items() if t.policy_id == SCRIPTED]
        for _ in range(40)
    ]
    assert {tuple(s) for s in scripted} == {(), ("attacker",)}
    assert 10 <= sum(map(len, scripted)) <= 30  # binomial(40, 0.5), p > 0.999
    again, _ = _runner({"attacker": 0.5})
    assert [
        [a for a, t in again.run_episode().trajectories.items() if t.policy_id == SCRIPTED]
        for _ in range(40)
    ] == scripted


def test_pool_per_agent_fractions_add_up():
    """Two agents' fractions share one draw: 0.3 + 0.7 scripts exactly one agent an
    episode, and each about as often as asked."""
    runner, _ = _runner({"attacker": 0.3, "defender": 0.7})
    scripted = [
        [a for a, t in runner.run_episode().trajectories.items() if t.policy_id == SCRIPTED]
        for _ in range(60)
    ]
    assert all(len(s) == 1 for s in scripted)
    defender = sum(s == ["defender"] for s in scripted)
    assert 30 <= defender <= 54  # binomial(60, 0.7): mean 42, sd 3.5


@pytest.mark.parametrize(
    "share, message",
    [
        ({"attacker": 1.5}, "scripted_opponents.attacker: must be within [0, 1]"),
        ({"attacker": "a lot"}, "scripted_opponents.attacker: expected a fraction"),
        ({"attacker": True}, "scripted_opponents.attacker: expected a fraction"),
        ({"attacker": 0.6, "defender": 0.6}, "scripted_opponents: the fractions add up"),
        ([0.5], "scripted_opponents: expected float or dict"),
    ],
)
def test_pool_per_agent_config_errors(share, message):
    with pytest.raises(ConfigError) as err:
        TrainConfig.from_dict({"scripted_opponents": share, "league": {"enabled": False}})
    assert str(err.value).startswith(message)


def test_pool_per_agent_unknown_agent_is_named():
    cfg = TrainConfig.from_dict(
        {"scripted_opponents": {"atacker": 0.2}, "league": {"enabled": False}}
    )
    with pytest.raises(ConfigError) as err:
        build_problem(cfg)
    assert str(err.value) == (
        "scripted_opponents: no agent 'atacker' in env 'usv'; its agents: attacker, defender"
    )
