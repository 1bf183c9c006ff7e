"""The league through the learner service: the weights broadcast carries the seats of the
next episodes and the snapshots they name, a scene plays them, the door accepts what it
played and the core books the results; accounting and resume keep the league's state."""

from __future__ import annotations

import functools

import pytest
import torch

import envs
from learner.algo.factory import make_algorithm
from learner.contract import wire
from learner.contract.config import TrainConfig
from learner.contract.problem import build_problem
from learner.contract.runner import SceneRunner
from learner.contract.seating import Seating, seats_played
from learner.service.core import PLAN_SIZE, LearnerCore
from learner.service.rundir import RunDir
from learner.service.validate import Rejected, validate_episode
from protos import mpo_pb2 as pb
from tests.support.helpers import counts_add_up


def _cfg(**league):
    return TrainConfig.from_dict(
        {
            "env": "usv",
            "scenes": 2,
            "steps": 50_000,
            "steps_per_round": 1_000,
            "eval_episodes": 0,
            "ppo": {"hidden": 16, "epochs": 1, "minibatch_size": 512},
            "league": {"snapshot_every": 1, "latest_ratio": 0.0, "start_env_steps": 0, **league},
            "runtime": {"buffer_rounds": 20.0},
        }
    )


def _core(tmp_path, cfg, state=None):
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    run = RunDir(tmp_path / "run", tensorboard=False)
    return LearnerCore(cfg, algo, problem, run, state=state)


def _scene(core, scene_id=0):
    """What a scene worker does with the broadcast: newest actors, the plan, snapshots."""
    msg = pb.Weights.FromString(core.weights()[1])
    version, weights, _ = wire.decode_weights(msg)
    runner = SceneRunner(envs.make("usv"), core.problem.mapping, scene_id, 1)
    runner.set_weights(weights, version)
    seating = Seating(runner.agents, core.problem.mapping, functools.partial(envs.scripted, "usv"))
    snapshots = {p: w for p, w in weights.items() if "@" in p}
    return runner, seating, wire.decode_plan(msg), snapshots


def _play(core, n, scene_id=0):
    runner, seating, plan, snapshots = _scene(core, scene_id)
    episodes = []
    for _ in range(n):
        seats = plan[runner.episode_index % len(plan)] if plan else {}
        episodes.append(runner.run_episode(**seating.kwargs(seats, scene_id, snapshots)))
    return episodes


def _round(core):
    """Push episodes played from the broadcast until a round is in, then train it."""
    while core.status()["buffer_steps"] < core.cfg.steps_per_round:
        for ep in _play(core, 2):
            core.ingest(ep)
    return core.train_once(timeout=5)


def test_plan_round_trips_and_names_only_sent_snapshots(tmp_path):
    core = _core(tmp_path, _cfg())
    _, _, plan, snapshots = _scene(core)
    assert plan == [{"attacker": "attacker@latest", "defender": "defender@latest"}] * PLAN_SIZE
    assert snapshots == {}  # no update yet: nothing frozen
    assert _round(core) is not None  # version 1: the first snapshots
    _, _, plan, snapshots = _scene(core)
    named = {p for seats in plan for p in seats.values() if "@v" in p}
    assert named and named <= {"attacker@v1", "defender@v1"}
    assert set(snapshots) == named  # the broadcast carries exactly the snapshots it names
    for seats in plan:  # latest_ratio 0: exactly one side newest, the other its snapshot
        assert sorted(seats.values()) in (
            ["attacker@latest", "defender@v1"],
            ["attacker@v1", "defender@latest"],
        )


def test_episodes_played_with_the_plan_are_accepted_and_booked(tmp_path):
    core = _core(tmp_path, _cfg())
    _round(core)
    episodes = _play(core, 6)
    played = [seats_played(ep, core.problem.mapping) for ep in episodes]
    assert any("@v1" in p for seats in played for p in seats.values())
    league = core.league.leagues[0]
    before = league.stats().get("league/attacker/games_vs_pool", 0) + league.stats().get(
        "league/defender/games_vs_pool", 0
    )
    for ep in episodes:
        assert core.ingest(ep) == "accepted"
    after = league.stats()["league/attacker/games_vs_pool"] + league.stats().get(
        "league/defender/games_vs_pool", 0
    )
    assert after - before == 6  # every episode was one learner against one snapshot
    row = _round(core)
    assert row["league/attacker/pool_size"] == 2.0
    assert core.status()["ratings"]["attacker@latest"] != 1200.0
    assert counts_add_up(core.status())


def test_the_door_takes_snapshots_of_the_agents_own_policy_only(tmp_path):
    core = _core(tmp_path, _cfg())
    (ep,) = _play(core, 1)
    problem = core.problem
    args = (problem.specs, problem.mapping, 0)
    ep.trajectories["defender"].policy_id = "defender@v3"
    validate_episode(ep, *args, allow_snapshots=True)
    with pytest.raises(Rejected) as err:
        validate_episode(ep, *args)  # no league: a snapshot is an unknown policy
    assert err.value.reason == "unknown_policy"
    for bad, reason in (
        ("attacker@v3", "unknown_policy"),  # not this seat's policy
        ("defender@vX", "unknown_policy"),
        ("defender@latest", "unknown_policy"),
    ):
        ep.trajectories["defender"].policy_id = bad
        with pytest.raises(Rejected) as err:
            validate_episode(ep, *args, allow_snapshots=True)
        assert err.value.reason == reason, bad
    ep.trajectories["defender"].policy_id = "defender@v3"
    ep.trajectories["attacker"].policy_id = "attacker@v3"
    with pytest.raises(Rejected) as err:
        validate_episode(ep, *args, allow_snapshots=True)
    assert err.value.reason == "no_learner"


def test_the_league_state_survives_a_checkpoint(tmp_path):
    torch.set_num_threads(1)
    core = _core(tmp_path, _cfg())
    for _ in range(2):
        _round(core)
    state = core.state()
    resumed = _core(tmp_path / "b", _cfg(), state=state)
    assert resumed.league.ratings() == core.league.ratings()
    assert resumed.league.leagues[0].pool() == core.league.leagues[0].pool()
    assert resumed.schedule == core.schedule


def test_the_league_starts_after_its_env_steps_and_resumes_so(tmp_path):
    """Before ``league.start_env_steps`` the run is as without a league (newest against
    newest, no snapshot sent); from the first round past it the league plays, and a resume
    on either side of it keeps that."""
    torch.set_num_threads(1)
    cfg = _cfg(start_env_steps=2_500)
    core = _core(tmp_path, cfg)
    rounds = 0
    while core.trained_env_steps < 2_500:
        assert core.league is None
        _, _, plan, snapshots = _scene(core)
        assert plan == [] and snapshots == {}  # scenes play newest against newest
        before = core.state()
        assert before["league"] is None
        _round(core)
        rounds += 1
    assert rounds >= 2  # rounds of 1,000 env steps: at least two before the league
    assert core.league is not None
    early = _core(tmp_path / "early", cfg, state=before)
    assert early.league is None  # resumed before the start: still waiting
    _round(core)  # the league's first update takes its first snapshots
    _, _, plan, snapshots = _scene(core)
    assert snapshots and {p for seats in plan for p in seats.values() if "@v" in p} == set(
        snapshots
    )
    resumed = _core(tmp_path / "late", cfg, state=core.state())
    assert resumed.league is not None
    assert resumed.league.leagues[0].pool() == core.league.leagues[0].pool()
