"""The league in the serial trainer on the USV duel: who is seated, what is trained on,
what is borrowed, the pool and ratings, and resume = no stop with the league's state."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learner.app.serial import SerialTrainer
from learner.contract.config import TrainConfig
from learner.contract.mapping import PolicyMapping
from learner.contract.problem import build_problem
from learner.service.league_play import league_never_seats, make_league, scene_sides


def _cfg(**over):
    base = {
        "env": "usv",
        "scenes": 2,
        "steps": 20_000,
        "steps_per_round": 1_500,
        "eval_episodes": 0,
        "eval_every": 0,
        "checkpoint_every": 1,
        "seed": 5,
        "ppo": {"hidden": 32, "epochs": 1, "minibatch_size": 512},
        "league": {"snapshot_every": 1, "pool_size": 2, "latest_ratio": 0.0, "start_env_steps": 0},
    }
    for key, value in over.items():
        if isinstance(value, dict):
            base[key] = {**base.get(key, {}), **value}
        else:
            base[key] = value
    return TrainConfig.from_dict(base).with_algo_defaults()


def _same_rows(row, expected, rel=1e-6, abs=1e-8, nan_ok=True):
    """``row`` has ``expected``'s values, timings aside."""
    for key, value in expected.items():
        if "seconds" in key or "SPS" in key or key == "time":
            continue
        assert row[key] == pytest.approx(value, rel=rel, abs=abs, nan_ok=nan_ok), key


def test_sides_come_from_teams_or_agents_and_a_shared_policy_turns_the_league_off():
    import envs
    from tests.support.toy_env import WalkEnv

    usv = envs.make("usv")
    assert scene_sides(usv, PolicyMapping(usv, "kind"), 0) == [["attacker"], ["defender"]]
    soccer = envs.make("soccer")
    sides = scene_sides(soccer, PolicyMapping(soccer, "team_kind"), 0)
    assert sorted(map(sorted, sides)) == [
        ["blue_goalie", "blue_striker"],
        ["red_goalie", "red_striker"],
    ]
    walk = WalkEnv()  # both walkers share the policy "walker": nothing to freeze apart
    assert scene_sides(walk, PolicyMapping(walk, "kind"), 0) is None
    cfg = TrainConfig.from_dict({"env": "tests.support.toy_env:WalkEnv"})
    assert make_league(cfg, build_problem(cfg).mapping) is None
    assert make_league(_cfg(algo="maddpg"), build_problem(_cfg()).mapping) is None


def test_the_run_says_when_its_league_would_never_seat_anyone_apart():
    shared = _cfg(env="soccer", policy_mapping="kind")
    why = league_never_seats(shared, build_problem(shared).mapping)
    assert why is not None and "policy_mapping: kind" in why and "team_kind" in why
    assert make_league(shared, build_problem(shared).mapping) is None  # as it says
    per_team = _cfg(env="soccer", policy_mapping="team_kind")
    assert league_never_seats(per_team, build_problem(per_team).mapping) is None
    assert make_league(per_team, build_problem(per_team).mapping) is not None
    usv = _cfg()
    assert league_never_seats(usv, build_problem(usv).mapping) is None
    off = _cfg(env="soccer", policy_mapping="kind", league={"enabled": False})
    assert league_never_seats(off, build_problem(off).mapping) is None  # off: nothing to say


def test_one_side_learns_against_a_snapshot_and_borrows_from_snapshots(tmp_path):
    torch.set_num_threads(1)
    trainer = SerialTrainer(_cfg(), tmp_path, progress=False)
    first = trainer.train_round()  # the pool is empty: every side learns
    assert first["league/attacker/pool_size"] == 1.0  # snapshot at version 1
    episodes = trainer.collect_round()
    for ep in episodes:
        ids = sorted(t.policy_id for t in ep.trajectories.values())
        # latest_ratio 0: exactly one side plays its newest weights, the other a snapshot
        assert ids in (["attacker", "defender@v1"], ["attacker@v1", "defender"]), ids
    rows = [trainer.train_round() for _ in range(4)]
    assert rows[-1]["league/attacker/pool_size"] == 2.0  # bounded by pool_size
    assert sorted(trainer.league.leagues[0].pool()["defender"]) == ["defender@v4", "defender@v5"]
    # each learner met snapshots, won some, and its Elo moved off the start
    assert rows[-1]["league/attacker/games_vs_pool"] > 0
    assert rows[-1]["league/attacker@latest/elo"] != 1200.0
    # MPO's selector borrows effective trajectories of same-kind snapshots
    borrowed = sum(r.get("attacker/selector/borrowed_trajs", 0) for r in rows)
    borrowed += sum(r.get("defender/selector/borrowed_trajs", 0) for r in rows)
    assert borrowed > 0
    # only learning trajectories are the policies' own
    for r in rows:
        own = r["attacker/selector/own_trajs"] + r["defender/selector/own_trajs"]
        assert own == r["attacker/charts/episodes"] + r["defender/charts/episodes"]


def test_a_league_that_waits_trains_as_no_league_until_its_start(tmp_path):
    """Until ``league.start_env_steps`` a run trains exactly as with the league off (same
    rows, update for update); from the first round past it, snapshots and their games."""
    torch.set_num_threads(1)
    waits = SerialTrainer(_cfg(league={"start_env_steps": 3_000}), tmp_path / "a", progress=False)
    off = SerialTrainer(_cfg(league={"enabled": False}), tmp_path / "b", progress=False)
    rounds = 0
    while waits.env_steps < 3_000:
        assert waits.league is None
        row_w, row_off = waits.train_round(), off.train_round()
        rounds += 1
        _same_rows(row_w, row_off)
        assert not any(key.startswith("league/") for key in row_w)
    assert rounds >= 2
    assert waits.league is not None  # started after the round that crossed 3,000
    row = waits.train_round()
    assert row["league/attacker/pool_size"] == 1.0
    ids = {t.policy_id for ep in waits.collect_round() for t in ep.trajectories.values()}
    version = waits.algo.version
    assert ids & {f"attacker@v{version}", f"defender@v{version}"}


def test_without_the_league_the_selector_borrows_nothing_and_trains_as_no_selector(tmp_path):
    """With one policy per kind and no league, no policy has a donor of its kind: the
    selector (``mode: borrow``) picks every own trajectory and borrows none, so the run
    trains update for update as with ``selector.enabled: false``. The default job is such
    a run until its league starts (``league.start_env_steps``)."""
    torch.set_num_threads(1)
    on = SerialTrainer(_cfg(league={"enabled": False}), tmp_path / "a", progress=False)
    off = SerialTrainer(
        _cfg(league={"enabled": False}, selector={"enabled": False}), tmp_path / "b", progress=False
    )
    for _ in range(3):
        row_on, row_off = on.train_round(), off.train_round()
        assert row_on["attacker/selector/own_trajs"] > 0
        for pid in ("attacker", "defender"):
            assert row_on[f"{pid}/selector/borrowed_trajs"] == 0.0
            assert row_on[f"{pid}/selector/capped_trajs"] == 0.0
        _same_rows(row_on, row_off)
    for nets in ("actors", "critics"):
        for pid, net in getattr(on.algo, nets).items():
            theirs = getattr(off.algo, nets)[pid].state_dict()
            for name, weight in net.state_dict().items():
                assert torch.equal(weight, theirs[name]), (nets, pid, name)


def test_resume_with_the_league_gives_the_same_next_update(tmp_path):
    torch.set_num_threads(1)
    straight = SerialTrainer(_cfg(), tmp_path / "a", progress=False)
    for _ in range(3):
        row_a = straight.train_round()
    stopped = SerialTrainer(_cfg(), tmp_path / "b", progress=False)
    for _ in range(2):
        stopped.train_round()
    stopped.checkpoint()
    del stopped
    resumed = SerialTrainer(_cfg(), tmp_path / "b", resume=True, progress=False)
    assert resumed.league.leagues[0].pool() == {
        "attacker": ["attacker@v1", "attacker@v2"],
        "defender": ["defender@v1", "defender@v2"],
    }
    row_b = resumed.train_round()
    _same_rows(row_b, row_a, rel=1e-5, abs=1e-7, nan_ok=False)
    assert straight.league.leagues[0].ratings() == pytest.approx(
        resumed.league.leagues[0].ratings()
    )


def test_scripted_players_in_the_league_and_the_evaluation_curve(tmp_path):
    torch.set_num_threads(1)
    cfg = _cfg(
        eval_every=1,
        eval_every_episodes=4,
        league={"latest_ratio": 0.0, "scripted_ratio": 1.0},
    )
    trainer = SerialTrainer(cfg, tmp_path, progress=False)
    row = trainer.train_round()
    assert (
        row["charts/scripted_episodes"]
        == row["attacker/charts/episodes"] + row["defender/charts/episodes"]
    )
    for agent in ("attacker", "defender"):
        rate = row[f"eval/{agent}/success_rate"]
        assert 0.0 <= row[f"eval/{agent}/ci95_low"] <= rate <= row[f"eval/{agent}/ci95_high"]
    ratings = trainer.league.leagues[0].ratings()
    assert ratings["scripted:defender"] != 1200.0  # the evaluation rated the fixed players
    assert np.isfinite(list(ratings.values())).all()


def test_booking_alike_episodes_from_the_kept_games_changes_no_rating(monkeypatch):
    """``LeaguePlay.record`` keeps each distinct (seats, results)'s checked game; 600
    episodes booked so must leave every rating and PFSP record exactly as booking each
    from scratch does, also when the kept games are forgotten on the way."""
    import learner.service.league_play as lp
    from learner.algo.factory import make_algorithm
    from learner.contract.episode import AgentTrajectory, Episode
    from learner.contract.players import latest_id
    from learner.contract.stats import SCRIPTED

    cfg = _cfg(league={"pool_size": 3, "latest_ratio": 0.2, "scripted_ratio": 0.2})
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    kept, fresh = make_league(cfg, problem.mapping), make_league(cfg, problem.mapping)
    for play in (kept, fresh):
        for version in (1, 2, 3):
            play.after_update(version, algo.actor_weights)
    monkeypatch.setattr(lp, "MAX_GAMES", 7)  # forgotten every 7 distinct games
    rng = np.random.default_rng(3)
    plans, _ = kept.plan(600)

    def traj(agent: str, pid: str, won: bool) -> AgentTrajectory:
        z = np.zeros(2, np.float32)
        flags = np.array([False, True])
        success = np.array([False, won])
        return AgentTrajectory(
            agent, pid, 0, z[:, None], z[:, None], z[:, None], z, flags, ~flags, success, z[:1]
        )

    for seats in plans:
        trajectories = {}
        for agent in problem.mapping.agents:
            pid = problem.mapping.policy_for(agent, 0)
            player = seats[pid]
            played = (
                pid
                if player == latest_id(pid)
                else SCRIPTED
                if player.startswith("scripted")
                else player
            )
            trajectories[agent] = traj(agent, played, bool(rng.random() < 0.4))
        episode = Episode(0, "w", trajectories)
        kept.record(episode)
        league = fresh.league_of(0)
        league.record(*fresh._result(episode))
    assert kept.leagues[0].ratings() == fresh.leagues[0].ratings()
    assert kept.leagues[0]._record == fresh.leagues[0]._record
    assert len(kept.leagues[0]._record) > 0
    assert len({r for r in kept.leagues[0].ratings().values()}) > 3  # they moved
