"""The ``imitation`` warm start: scripted demonstrations cloned into the policies before the
first update (learner/algo/imitation.py, learner/service/warm_start.py)."""

import json

import numpy as np
import pytest
import torch

from learner.algo.factory import make_algorithm
from learner.algo.imitation import demo_batches
from learner.app.serial import SerialTrainer
from learner.contract import columns as C
from learner.contract.config import ConfigError, TrainConfig
from learner.contract.problem import build_problem
from learner.service.warm_start import IMITATION_FILE, demonstrations, warm_start

SHORT = {"max_steps": 120}


def _cfg(**over):
    base = {
        "env": "soccer",
        "env_config": SHORT,
        "scenes": 1,
        "steps": 600,
        "steps_per_round": 600,
        "eval_episodes": 0,
        "eval_every": 0,
        "ppo": {"hidden": 32},
        "imitation": {"episodes": 6, "epochs": 40, "minibatch_size": 128, "lr": 3e-3},
    }
    base.update(over)
    return TrainConfig.from_dict(base)


def test_demonstrations_are_the_scripted_players_and_seeded():
    cfg = _cfg()
    problem = build_problem(cfg)
    first = demonstrations(cfg, problem)
    again = demonstrations(cfg, problem)
    assert len(first) == 6
    for a, b in zip(first, again, strict=True):
        for agent in problem.agents:
            assert np.array_equal(a.trajectories[agent].actions, b.trajectories[agent].actions)
    for agent in problem.agents:  # recorded as the scripted players' steps
        assert first[0].trajectories[agent].policy_id == "scripted"
    # another run seed: other start states
    other = demonstrations(_cfg(seed=1), problem)
    assert not np.array_equal(first[0].trajectories["blue_striker"].obs[0],
                              other[0].trajectories["blue_striker"].obs[0])  # fmt: skip


def test_cloning_fits_the_demonstrated_actions():
    torch.manual_seed(0)
    cfg = _cfg()
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    episodes = demonstrations(cfg, problem)
    batches = demo_batches(algo, episodes)
    assert set(batches) == set(problem.specs)  # every policy has its agents' steps
    steps = sum(len(ep.trajectories["blue_goalie"]) for ep in episodes)
    assert batches["blue_goalie"][C.OBS].shape[0] == steps
    before = {}
    with torch.no_grad():
        for pid, b in batches.items():
            logp, _ = algo.actors[pid].log_prob(b[C.OBS], b[C.ACTIONS])
            before[pid] = float(-logp.mean())
    stats = warm_start(cfg, problem, algo)
    assert algo.version == 0  # cloning is not an update
    for pid in problem.specs:
        n_actions = problem.specs[pid].act_dim
        # at initialisation the actor is near uniform: nll ~ log(n actions)
        assert before[pid] == pytest.approx(np.log(n_actions), abs=0.05)
        assert stats[f"{pid}/imitation/nll"] < 0.5 * before[pid], pid
        assert stats[f"{pid}/imitation/accuracy"] > 0.7, pid  # measured 0.79 (striker)
        assert stats[f"{pid}/imitation/samples"] == batches[pid][C.OBS].shape[0]
    assert stats["imitation/episodes"] == 6
    assert stats["imitation/env_steps"] == sum(ep.num_steps for ep in episodes)
    assert stats["imitation/seconds"] >= stats["imitation/play_seconds"] > 0


def test_off_by_default_and_refused_where_it_cannot_work():
    cfg = TrainConfig.from_dict({"env": "soccer"})
    assert cfg.imitation.episodes == 0
    assert warm_start(cfg, build_problem(cfg), None) is None
    with pytest.raises(ConfigError, match="imitation.episodes"):
        TrainConfig.from_dict({"algo": "maddpg", "imitation": {"episodes": 5}})
    with pytest.raises(ConfigError, match="imitation.episodes"):
        TrainConfig.from_dict({"env": "gym:CartPole-v1", "imitation": {"episodes": 5}})
    with pytest.raises(ConfigError, match="imitation.episodes"):
        TrainConfig.from_dict({"imitation": {"episodes": -1}})
    with pytest.raises(ConfigError, match="imitation.lr"):
        TrainConfig.from_dict({"imitation": {"lr": 0}})


def test_serial_run_starts_from_the_clone_and_counts_its_time(tmp_path):
    torch.set_num_threads(1)
    cfg = _cfg(time_limit=0.0)
    trainer = SerialTrainer(cfg, tmp_path / "run", progress=False)
    stats = json.loads((tmp_path / "run" / IMITATION_FILE).read_text())
    assert stats["imitation/episodes"] == 6
    assert trainer.wall == pytest.approx(stats["imitation/seconds"])
    # the first weights the scenes act with are the clone: its greedy actions match the
    # demonstrations on most of their steps
    probe = demonstrations(cfg, trainer.problem)[0].trajectories["blue_goalie"]
    actor = trainer.algo.actors["blue_goalie"]
    with torch.no_grad():
        best = actor.distribution(torch.as_tensor(probe.obs)).logits.argmax(-1).numpy()
    assert np.mean(best == probe.actions) > 0.8
