"""A learner core for the toy walk scene, and episodes to push at it."""

from __future__ import annotations

import time

import envs
from learner.algo.factory import make_algorithm
from learner.contract.config import TrainConfig
from learner.contract.problem import build_problem
from learner.contract.runner import SceneRunner
from learner.service.core import LearnerCore
from learner.service.rundir import RunDir
from tests.support.toy_env import WalkEnv

TOY = "tests.support.toy_env:WalkEnv"


def toy_cfg(**over) -> TrainConfig:
    data = {
        "env": TOY,
        "scenes": 2,
        "steps": 2_000,
        "steps_per_round": 200,
        "eval_episodes": 0,
        "checkpoint_every": 1,
        "ppo": {"hidden": 16, "minibatch_size": 64, "epochs": 2},
        # room for the tests' pushes without a training thread draining the buffer
        "runtime": {"buffer_rounds": 20.0},
    }
    data.update(over)
    return TrainConfig.from_dict(data)


def toy_core(tmp_path, **over) -> LearnerCore:
    cfg = toy_cfg(**over)
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    return LearnerCore(cfg, algo, problem, RunDir(tmp_path / "run", tensorboard=False))


def toy_episodes(core: LearnerCore, n: int, scene_id: int = 0, seed: int = 0):
    runner = SceneRunner(
        envs.make(TOY), core.problem.mapping, scene_id, seed, worker_id=f"scene-{scene_id}"
    )
    runner.set_weights(core.algo.actor_weights(), core.algo.version)
    return [runner.run_episode() for _ in range(n)]


def counts_add_up(status: dict) -> bool:
    """Every received episode ended as exactly one of the learner's outcomes (a live
    status: or is in the update in progress)."""
    parts = ("trained", "stale", "rejected", "duplicate", "overflow", "buffered")
    counted = sum(status[f"episodes_{p}"] for p in parts) + status.get("episodes_training", 0)
    return status["episodes_received"] == counted


class SlowWalkEnv(WalkEnv):
    """The toy walk with a pause in each step, so that an episode lasts long enough for a
    worker to be stopped in the middle of one."""

    def __init__(self, step_seconds: float = 0.02, max_steps: int = 40, goal: int = 3):
        super().__init__(max_steps=max_steps, goal=goal)
        self.step_seconds = step_seconds

    def step(self, actions):
        time.sleep(self.step_seconds)
        return super().step(actions)
