"""The learner's update spread over N ranks (``runtime.learner_ranks``,
``learner/service/ranks.py``) against one process, on one round of USV episodes.

For one round of recorded USV duel episodes (``--round-steps`` env steps, the default
network 3 x 128), the wall-clock seconds of ``PPOAlgorithm.update(episodes)``, the whole
update (selection, GAE, batching and training), each on its own copy of the same algorithm:

- ``plain``: one process, the plain per-policy loop (``ppo.fast_update: false``);
- ``stacked``: one process, the stacked update (``ppo.fast_update: true``, the default);
- ``ranks=N``: the plain loop's math over N ranks: this process as rank 0 and N - 1 Ray
  actors (``RankActor``, 0 CPUs, one torch thread each, gloo on 127.0.0.1).

``torch.set_num_threads(1)`` here too, as in the learner actor. The timings alternate
(``--repeats`` rounds of plain, stacked, ranks...), so that a busy moment hits all alike;
the table gives each one's best and median and its speed-up over ``plain``. A speed-up of
N ranks needs N free cores: on a 2-core machine, 2 ranks at most.

    python benchmarks/learner_ranks.py                     # ranks 2, 5 repeats
    python benchmarks/learner_ranks.py --ranks 2 4 --repeats 3 --out /tmp/ranks.json

Nothing is asserted; the JSON (``--out``) holds every timing and the settings.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import os
import statistics
import time
from pathlib import Path

import torch

import envs
from learner.algo.factory import make_algorithm
from learner.contract.config import TrainConfig
from learner.contract.problem import build_problem
from learner.contract.runner import SceneRunner, collect

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "learner_ranks.json"


def record(cfg: TrainConfig, algo, steps: int, seed: int) -> list:
    """One round of episodes from two scenes acting with ``algo``'s actors."""
    problem = build_problem(cfg)
    runners = [SceneRunner(envs.make(cfg.env), problem.mapping, i, seed) for i in range(2)]
    for runner in runners:
        runner.set_weights(algo.actor_weights(), algo.version)
    return collect(runners, steps)


def measure(ranks: list[int], round_steps: int, repeats: int, seed: int) -> dict:
    import ray

    from learner.service.ranks import RankGroup

    torch.set_num_threads(1)
    base = TrainConfig.from_dict({"env": "usv", "seed": seed, "steps_per_round": round_steps})
    problem = build_problem(base)
    algo = make_algorithm(base, problem.specs, problem.mapping)
    episodes = record(base, algo, round_steps, seed)
    variants: dict[str, object] = {}
    for name, fast in (("plain", False), ("stacked", True)):
        copy_ = copy.deepcopy(algo)
        copy_.cfg = dataclasses.replace(copy_.cfg, fast_update=fast)
        variants[name] = copy_
    groups = []
    ray.init(num_cpus=max(ranks), include_dashboard=False, log_to_driver=False)
    try:
        for n in ranks:
            cfg = TrainConfig.from_dict(
                {**base.to_dict(), "runtime": {**base.to_dict()["runtime"], "learner_ranks": n}}
            )
            copy_ = copy.deepcopy(algo)
            copy_.cfg = dataclasses.replace(copy_.cfg, fast_update=False)
            group = RankGroup(cfg, copy_, "cpu", {"num_cpus": 0})
            copy_.trainer = group
            groups.append(group)
            variants[f"ranks={n}"] = copy_
        seconds: dict[str, list[float]] = {name: [] for name in variants}
        for a in variants.values():  # a first update of each, untimed: warm-up
            a.update(episodes, 0.0)
        for _ in range(repeats):
            for name, a in variants.items():
                start = time.perf_counter()
                a.update(episodes, 0.0)
                seconds[name].append(time.perf_counter() - start)
    finally:
        for group in groups:
            group.close()
        ray.shutdown()
    steps = sum(ep.num_steps for ep in episodes)
    plain = min(seconds["plain"])
    return {
        "round_env_steps": steps,
        "episodes": len(episodes),
        "seconds": seconds,
        "best_seconds": {k: min(v) for k, v in seconds.items()},
        "median_seconds": {k: statistics.median(v) for k, v in seconds.items()},
        "speedup_over_plain": {k: plain / min(v) for k, v in seconds.items()},
        "env_steps_per_s": {k: steps / min(v) for k, v in seconds.items()},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ranks", type=int, nargs="+", default=[2], help="N of each variant")
    parser.add_argument("--round-steps", type=int, default=TrainConfig().steps_per_round)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    if any(n < 2 for n in args.ranks) or args.repeats < 1 or args.round_steps < 1:
        parser.error("--ranks must be >= 2, --repeats and --round-steps >= 1")
    result = measure(args.ranks, args.round_steps, args.repeats, args.seed)
    cores = os.cpu_count() or 1
    print(f"update() of one round: {result['round_env_steps']:,} env steps, {cores} cores")
    print(f"{'variant':<10}  {'best s':>7}  {'median s':>8}  {'env steps/s':>11}  over plain")
    for name in result["seconds"]:
        print(
            f"{name:<10}  {result['best_seconds'][name]:>7.3f}  "
            f"{result['median_seconds'][name]:>8.3f}  "
            f"{result['env_steps_per_s'][name]:>11,.0f}  "
            f"{result['speedup_over_plain'][name]:.2f}x"
        )
    report = {
        "config": {**vars(args), "out": args.out.name, "torch_threads": 1, "cpu_count": cores},
        "results": result,
        "versions": {"torch": torch.__version__},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
