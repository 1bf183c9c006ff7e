"""Any gymnasium env runs as a one-kind scene: the PPO core solves CartPole."""

import json

import pytest
import torch

from learner.app.serial import SerialTrainer
from learner.contract.config import TrainConfig


@pytest.mark.slow
def test_ppo_learns_cartpole(tmp_path):
    torch.set_num_threads(1)
    cfg = TrainConfig.from_dict(
        {
            "env": "gym:CartPole-v1",
            "algo": "ippo",
            "scenes": 2,
            "steps": 30_000,
            "steps_per_round": 2_048,
            "eval_episodes": 0,
            "seed": 1,
            "ppo": {
                "hidden": 64,
                "lr": 1e-3,
                "minibatch_size": 256,
                "epochs": 10,
                "lr_schedule": "constant",
            },
        }
    ).with_algo_defaults()
    SerialTrainer(cfg, tmp_path / "run", progress=False).train()
    rows = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    first = rows[0]["agent/charts/episodic_return"]
    last = max(r["agent/charts/episodic_return"] for r in rows[-3:])
    print(f"CartPole return: first round {first:.0f}, best of the last three {last:.0f}")
    assert first < 50
    assert last > 200
