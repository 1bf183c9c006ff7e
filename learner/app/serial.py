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
from learner.algo.schedule import TrainSchedule
from learner.app.summary import (
    log_videos,
    periodic_eval,
    periodic_video,
    progress_bar,
    progress_text,
    scripted_eval,
    write_summary,
)
from learner.contract.config import TrainConfig
from learner.contract.episode import Episode
from learner.contract.problem import build_problem, opponent_pool
from learner.contract.runner import SceneRunner, collect
from learner.contract.stats import round_stats
from learner.service.league_play import league_waits, make_league
from learner.service.rundir import RunDir, checkpoint_due
from learner.service.warm_start import warm_start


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
        self.league = make_league(cfg, self.problem.mapping)
        self._league_due = league_waits(cfg, 0)  # made in _start_league when due
        self._checkpointed = time.monotonic()  # when the last checkpoint was written
        self.schedule = TrainSchedule.new(cfg.steps, cfg.time_limit)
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
            torch.set_num_threads(1)
            if cfg.imitation.episodes > 0:  # the untrained policies, before the clone
                self.untrained = scripted_eval(cfg, self.problem, self.algo.actor_weights())
            warm = warm_start(cfg, self.problem, self.algo, self.run)
            if warm is not None:
                self.wall = warm["imitation/seconds"]  # counted in the time limit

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
            "schedule": self.schedule.state_dict(),
            "league": self.league.state_dict() if self.league else None,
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
        self.schedule = TrainSchedule.from_state(
            state.get("schedule"), self.env_steps, self.wall, self.cfg.steps, self.cfg.time_limit
        )
        self._start_league()
        if self.league and state.get("league"):
            self.league.load_state_dict(state["league"])
        self.run.truncate_metrics(self.algo.version)

    def checkpoint(self) -> None:
        self.run.save_checkpoint(self.state(), self.algo.version)
        self._checkpointed = time.monotonic()

    def _start_league(self) -> None:
        """The league, once the run has trained ``league.start_env_steps``."""
        if self._league_due and not league_waits(self.cfg, self.env_steps):
            self._league_due = False
            self.league = make_league(self.cfg, self.problem.mapping, self.env_steps)

    # -- the loop -------------------------------------------------------------
    def collect_round(self) -> list:
        weights = self.algo.actor_weights()
        for runner in self.runners:
            runner.set_weights(weights, self.algo.version)
        if not self.league:
            return collect(self.runners, self.cfg.steps_per_round)
        return collect(self.runners, self.cfg.steps_per_round, self._league_episode)

    def _league_episode(self, runner: SceneRunner) -> Episode:
        """One episode with the league's seating for it, its result booked."""
        episode = runner.run_episode(**self.league.episode_kwargs(runner.scene_id))
        self.league.record(episode)
        return episode

    def train_round(self) -> dict[str, Any]:
        start = time.perf_counter()
        episodes = self.collect_round()
        collected = time.perf_counter()
        steps = sum(ep.num_steps for ep in episodes)
        stats = self.algo.update(episodes, self.schedule.progress(self.env_steps, self.wall))
        if self.league:
            self.league.after_update(self.algo.version, self.algo.actor_weights)
            stats.update(self.league.stats())
        done = time.perf_counter()
        self.env_steps += steps
        self.episodes += len(episodes)
        self.rounds += 1
        self._start_league()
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
        if self.cfg.eval_every and self.rounds % self.cfg.eval_every == 0:
            evaluated, results = periodic_eval(self.cfg, self.problem, self.algo.actor_weights())
            if self.league and results:
                self.league.rate_evaluation(results)
                evaluated.update(self.league.stats())
            row.update(evaluated)
        if self.cfg.video_every and self.rounds % self.cfg.video_every == 0:
            videos = periodic_video(self.cfg, self.problem, self.algo.actor_weights())
            log_videos(self.run, videos, self.env_steps)
        self.run.log(row)
        return row

    def train(self) -> dict[str, Any]:
        """Run to the budget, checkpoint, evaluate; returns the summary."""
        torch.set_num_threads(1)
        if self.untrained is None:
            self.untrained = scripted_eval(self.cfg, self.problem, self.algo.actor_weights())
        bar = progress_bar(self.cfg.steps, self.env_steps, self.progress)
        try:
            limit = self.cfg.time_limit
            while self.env_steps < self.cfg.steps and not (limit and self.wall >= limit):
                row = self.train_round()
                bar.update(min(self.env_steps, self.cfg.steps) - bar.n)
                bar.set_postfix_str(progress_text(row), refresh=False)
                since = time.monotonic() - self._checkpointed
                cfg = self.cfg
                if checkpoint_due(self.rounds, cfg.checkpoint_every, since, cfg.checkpoint_seconds):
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
