"""The serial trainer: M scenes, the selector and the update in one process.

The distributed runtime places the same pieces (``SceneRunner``,
``make_algorithm``, ``RunDir``, ``evaluate``) in other processes; this file is
the whole loop, readable top to bottom, for debugging and fast tests.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import torch

import envs
from learner.algo.factory import make_algorithm
from learner.app.summary import progress_bar, progress_text, scripted_eval, write_summary
from learner.contract.config import TrainConfig
from learner.contract.problem import build_problem, opponent_pool
from learner.contract.runner import SceneRunner, collect
from learner.contract.stats import round_stats
from learner.service.rundir import RunDir


class SerialTrainer:
    def __init__(
        self,
        cfg: TrainConfig,
        out: str | Path,
        resume: bool = False,
        device: str = "cpu",
        progress: bool = True,
    ):
        self.cfg = cfg
        self.run = RunDir(out)
        self.problem = build_problem(cfg)
        self.algo = make_algorithm(cfg, self.problem.specs, self.problem.mapping, device)
        self.runners = [
            SceneRunner(
                envs.make(cfg.env, **cfg.env_config),
                self.problem.mapping,
                i,
                cfg.seed,
                worker_id=f"scene-{i}",
                **opponent_pool(cfg),
            )
            for i in range(cfg.scenes)
        ]
        self.env_steps = 0
        self.episodes = 0
        self.rounds = 0
        self.wall = 0.0
        self.untrained: dict[str, Any] | None = None
        self.progress = progress
        if resume:
            self._restore()
        else:
            self.run.write_config(cfg.to_dict())

    # -- checkpoints ----------------------------------------------------------
    def state(self) -> dict[str, Any]:
        return {
            "algo": self.algo.state_dict(),
            "counters": {
                "env_steps": self.env_steps,
                "episodes": self.episodes,
                "rounds": self.rounds,
                "wall": self.wall,
            },
            "episode_index": [r.episode_index for r in self.runners],
            "untrained": self.untrained,
        }

    def _restore(self) -> None:
        state = self.run.load_checkpoint()
        self.algo.load_state_dict(state["algo"])
        c = state["counters"]
        self.env_steps, self.episodes = c["env_steps"], c["episodes"]
        self.rounds, self.wall = c["rounds"], c["wall"]
        for runner, index in zip(self.runners, state["episode_index"], strict=False):
            runner.episode_index = index
        self.untrained = state.get("untrained")
        self.run.truncate_metrics(self.algo.version)

    def checkpoint(self) -> None:
        self.run.save_checkpoint(self.state(), self.algo.version)

    # -- the loop -------------------------------------------------------------
    def collect_round(self) -> list:
        weights = self.algo.actor_weights()
        for runner in self.runners:
            runner.set_weights(weights, self.algo.version)
        return collect(self.runners, self.cfg.steps_per_round)

    def train_round(self) -> dict[str, Any]:
        start = time.perf_counter()
        episodes = self.collect_round()
        collected = time.perf_counter()
        steps = sum(ep.num_steps for ep in episodes)
        progress = min(self.env_steps / self.cfg.steps, 1.0)
        stats = self.algo.update(episodes, progress)
        done = time.perf_counter()
        self.env_steps += steps
        self.episodes += len(episodes)
        self.rounds += 1
        self.wall += done - start
        row = {
            "charts/env_steps": self.env_steps,
            "updates": self.algo.version,
            "episodes": self.episodes,
            "time": self.wall,
            "charts/SPS": steps / (done - start),
            "charts/collect_SPS": steps / max(collected - start, 1e-9),
            "charts/update_seconds": done - collected,
            **round_stats(episodes),
            **stats,
        }
        self.run.log(row)
        return row

    def train(self) -> dict[str, Any]:
        """Run to the budget, checkpoint, evaluate; returns the summary."""
        torch.set_num_threads(1)
        if self.untrained is None:
            self.untrained = scripted_eval(self.cfg, self.problem, self.algo.actor_weights())
        bar = progress_bar(self.cfg.steps, self.env_steps, self.progress)
        try:
            while self.env_steps < self.cfg.steps:
                row = self.train_round()
                bar.update(min(self.env_steps, self.cfg.steps) - bar.n)
                bar.set_postfix_str(progress_text(row), refresh=False)
                if self.rounds % self.cfg.checkpoint_every == 0:
                    self.checkpoint()
        finally:
            bar.close()
        self.checkpoint()
        summary = self.summarise()
        self.run.close()
        return summary

    def summarise(self) -> dict[str, Any]:
        counters = {
            "env_steps": self.env_steps,
            "updates": self.algo.version,
            "episodes": self.episodes,
            "wall_seconds": self.wall,
        }
        weights = self.algo.actor_weights()
        return write_summary(self.cfg, self.problem, self.run, weights, counters, self.untrained)
