"""The serial trainer on the toy walk scene: it learns, and resume = no stop."""

import json

import numpy as np
import pytest
import torch

from learner.app.serial import SerialTrainer
from learner.contract.config import TrainConfig
from learner.contract.problem import build_problem
from learner.eval.evaluate import evaluate

TOY = "tests.support.toy_env:WalkEnv"


def _cfg(**over):
    base = {
        "env": TOY,
        "algo": "mpo",
        "scenes": 2,
        "steps": 6_000,
        "steps_per_round": 600,
        "eval_episodes": 0,
        "checkpoint_every": 1,
        "seed": 3,
        "ppo": {
            "hidden": 32,
            "lr": 3e-3,
            "epochs": 4,
            "minibatch_size": 128,
            "ent_coef": 0.01,
            "lr_schedule": "constant",
        },
    }
    base.update(over)
    return TrainConfig.from_dict(base).with_algo_defaults()


def _success(trainer, weights, episodes=200):
    res = evaluate(TOY, {}, trainer.problem.mapping, weights, episodes, seed=11)
    return np.mean([r["success_rate"] for r in res.values()])


@pytest.mark.slow
def test_mpo_success_rate_rises(tmp_path):
    torch.set_num_threads(1)
    trainer = SerialTrainer(_cfg(), tmp_path / "run", progress=False)
    trainer.train()
    rows = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    # success of the acting (sampling) policy in the first round vs the last two
    before = rows[0]["walker/charts/success_rate"]
    after = np.mean([r["walker/charts/success_rate"] for r in rows[-2:]])
    greedy = _success(trainer, trainer.algo.actor_weights())
    print(f"toy walk success: round 1 {before:.2f} -> last rounds {after:.2f}, greedy {greedy:.2f}")
    assert before < 0.35
    assert after > before + 0.4
    assert greedy > 0.9
    assert len(rows) == trainer.algo.version
    assert rows[-1]["charts/env_steps"] >= 6_000
    # both walkers share kind "walker" but have one policy: nothing is borrowed
    assert all(r["walker/selector/borrowed_trajs"] == 0 for r in rows)
    assert (tmp_path / "run" / "checkpoints" / "latest.pt").exists()
    assert (tmp_path / "run" / "config.yaml").exists()
    assert list((tmp_path / "run" / "tb").glob("events.*"))


def test_population_shares_between_members(tmp_path):
    torch.set_num_threads(1)
    cfg = _cfg(population=2, policy_mapping="agent", steps=1_200)
    problem = build_problem(cfg)
    assert sorted(problem.specs) == ["walker_0.0", "walker_0.1", "walker_1.0", "walker_1.1"]
    cfg = _cfg(population=2, steps=1_200)
    trainer = SerialTrainer(cfg, tmp_path / "pop", progress=False)
    assert sorted(trainer.problem.specs) == ["walker.0", "walker.1"]
    row = trainer.train_round()
    # scene 0 plays member 0, scene 1 member 1: each borrows effective walks of the other
    assert row["walker.0/charts/episodes"] > 0 and row["walker.1/charts/episodes"] > 0
    for pid in ("walker.0", "walker.1"):
        own = row[f"{pid}/selector/own_steps"]
        assert 0 < row[f"{pid}/selector/borrowed_steps"] <= own


def _weights(trainer):
    return {pid: a.state_dict() for pid, a in trainer.algo.actors.items()}


def test_resume_gives_the_same_next_update(tmp_path):
    torch.set_num_threads(1)
    straight = SerialTrainer(_cfg(steps=1_800), tmp_path / "a", progress=False)
    for _ in range(3):
        row_a = straight.train_round()

    stopped = SerialTrainer(_cfg(steps=1_800), tmp_path / "b", progress=False)
    for _ in range(2):
        stopped.train_round()
    stopped.checkpoint()
    del stopped
    resumed = SerialTrainer(_cfg(steps=1_800), tmp_path / "b", resume=True, progress=False)
    assert resumed.algo.version == 2 and resumed.rounds == 2
    row_b = resumed.train_round()

    for key in (
        "walker/losses/policy_loss",
        "walker/losses/value_loss",
        "charts/env_steps",
        "walker/charts/episodic_return",
    ):
        assert row_b[key] == pytest.approx(row_a[key], rel=1e-5, abs=1e-7), key
    wa, wb = _weights(straight), _weights(resumed)
    for pid in wa:
        for name in wa[pid]:
            torch.testing.assert_close(wa[pid][name], wb[pid][name], rtol=1e-5, atol=1e-6)
    lines = (tmp_path / "b" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x)["updates"] for x in lines] == [1, 2, 3]


def test_low_probability_borrowed_steps_are_dropped():
    import gymnasium as gym

    from learner.algo.ppo import PPOAlgorithm
    from learner.contract.config import PPOConfig, SelectorConfig
    from learner.contract.mapping import PolicySpec
    from tests.support.fixtures import episode, traj

    box = gym.spaces.Box(-1, 1, (2,), np.float32)
    obs = gym.spaces.Box(-1, 1, (2,), np.float32)
    specs = {p: PolicySpec(p, "boat", obs, box, critic_dim=4) for p in ("p0", "p1")}
    algo = PPOAlgorithm(
        specs, None, PPOConfig(hidden=8, minibatch_size=4, epochs=1), SelectorConfig()
    )
    far = np.full((3, 2), 50.0, np.float32)  # density ~ 0 under N(0, 0.6): dropped
    near = np.zeros((3, 2), np.float32)
    ep0 = episode(
        traj("a", "p0", [0, 0, 1.0], True, act_dim=2, actions=far),
        traj("b", "p1", [0, 0, 0.0], False, act_dim=2, actions=near),
    )
    ep1 = episode(
        traj("a", "p1", [0, 0, 1.0], True, act_dim=2, actions=near),
        traj("b", "p0", [0, 0, 0.0], False, act_dim=2, actions=near),
    )
    stats = algo.update([ep0, ep1])
    # p1 borrows p0's won trajectory (3 far steps): all 3 dropped; p0 borrows 3 near steps
    assert stats["p1/selector/borrowed_steps"] == 3
    assert stats["p1/selector/dropped_steps"] == 3
    assert stats["p0/selector/dropped_steps"] == 0
    assert stats["p1/losses/samples"] == 6  # own 6 steps, borrowed 3 dropped
    assert stats["p0/losses/samples"] == 9


def test_time_limit_stops_the_run_before_the_budget(tmp_path):
    cfg = _cfg(steps=600_000, time_limit=0.001)  # any round takes longer than a millisecond
    summary = SerialTrainer(cfg, tmp_path, progress=False).train()
    assert summary["updates"] == 1 and summary["env_steps"] < 600_000


def test_the_entropy_weight_and_lr_anneal_with_the_schedule_or_stay():
    import gymnasium as gym

    from learner.algo.ppo import PPOAlgorithm
    from learner.contract.config import PPOConfig, SelectorConfig
    from learner.contract.mapping import PolicySpec
    from tests.support.fixtures import episode, traj

    box = gym.spaces.Box(-1, 1, (2,), np.float32)
    specs = {p: PolicySpec(p, "boat", box, box, critic_dim=4) for p in ("p0", "p1")}
    ep = episode(
        traj("a", "p0", [0, 0, 1.0], True, act_dim=2),
        traj("b", "p1", [0, 0, 0.0], False, act_dim=2),
    )
    for schedule, expected in (("linear", 0.0025), ("constant", 0.01)):
        cfg = PPOConfig(hidden=8, minibatch_size=4, epochs=1, ent_coef=0.01)
        cfg.ent_schedule = schedule
        algo = PPOAlgorithm(specs, None, cfg, SelectorConfig())
        stats = algo.update([ep], progress=0.75)
        assert stats["p0/charts/ent_coef"] == pytest.approx(expected)
        assert stats["p0/charts/learning_rate"] == pytest.approx(3e-4 * 0.25)


def test_teams_and_team_evaluation():
    import envs
    from learner.contract.mapping import PolicyMapping
    from learner.eval.evaluate import evaluate_teams, teams

    assert teams("usv", {}, ["attacker", "defender"]) == {}  # one-boat "teams": none
    soccer = ["blue_goalie", "blue_striker", "red_goalie", "red_striker"]
    assert teams("soccer", {}, soccer) == {
        "blue": ["blue_goalie", "blue_striker"],
        "red": ["red_goalie", "red_striker"],
    }
    mapping = PolicyMapping(envs.make("soccer"), "team_kind")
    out = evaluate_teams("soccer", {"max_steps": 150}, mapping, None, 12, 0)  # all scripted
    for team, r in out.items():
        g = r["goal_difference"]
        assert g["episodes"] == 12 and g["scored"] + g["conceded"] <= 12
        striker, goalie = r["agents"][f"{team}_striker"], r["agents"][f"{team}_goalie"]
        assert striker["successes"] == g["scored"]  # the striker wins when its team scores
        assert goalie["successes"] == 12 - g["conceded"]
    # the same seeded start states for both teams: blue's goals are red's conceded ones
    assert out["blue"]["goal_difference"]["scored"] == out["red"]["goal_difference"]["conceded"]
