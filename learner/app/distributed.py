"""``mpo train`` distributed: a learner actor and M scene worker actors on Ray.

By default an embedded local Ray instance (no cluster needed); with
``address="auto"`` (or inside ``ray job submit``) the same job on an existing
cluster. The driver only starts the actors, watches the learner's status for
the progress bar, and writes the summary at the end.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import ray

from learner.algo.factory import make_algorithm
from learner.app.job import Job
from learner.app.summary import episode_accounting, scripted_eval, write_summary
from learner.contract.config import TrainConfig
from learner.contract.problem import build_problem
from learner.service.ray_init import init_ray
from learner.service.rundir import RunDir

UNTRAINED = "eval_untrained.json"  # the start-of-run evaluation, kept for --resume


def launch(
    cfg: TrainConfig,
    out: Path,
    resume: bool = False,
    device: str = "cpu",
    progress: bool = True,
    address: str | None = None,
) -> dict[str, Any]:
    """Run ``cfg`` to its budget on Ray; returns the summary (also summary.json)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    problem = build_problem(cfg)
    run = RunDir(out, tensorboard=False)
    if not resume:
        fresh = make_algorithm(cfg, problem.specs, problem.mapping)
        run.write_json(UNTRAINED, scripted_eval(cfg, problem, fresh.actor_weights()))
    started = init_ray(address)
    job = None
    try:
        t0 = time.monotonic()
        job = Job(cfg, out, resume, device)
        job.wait(progress)
        end = job.shutdown()
        wall = time.monotonic() - t0
    finally:
        if job is not None:
            job.finish_evaluation()  # its thread must not call Ray after the shutdown
        if started:
            ray.shutdown()
    s = end["status"]
    counters = {
        "env_steps": s["trained_env_steps"],
        "updates": end["version"],
        "episodes": s["episodes_trained"],
        "wall_seconds": wall,
    }
    extra = {
        "workers": end["workers"],
        "failed_workers": s["failed_workers"],  # given up on after their restarts: the error
        "removed": s["removed"],  # per worker scaled away: its last episode finished or abandoned
        "placement": s["placement"],  # the node, host and pid of the learner and each worker
        # the learner restarted from its checkpoint by the driver: why, how long, what was lost
        "learner_restarts": job.learner_restarts,
        # flow control: the credit ledger, and the env steps played in vain
        "flow_control": {
            **s["credits"],
            "env_steps_stale": s["env_steps_stale"],
            "env_steps_overflow": s["env_steps_overflow"],
        },
    }
    untrained = run.read_json(UNTRAINED)
    counts = episode_accounting(s)  # how every episode sent ended: trained, stale, lost...
    return write_summary(cfg, problem, run, end["weights"], counters, untrained, extra, counts)
