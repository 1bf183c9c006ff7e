"""Run one of the paper's experiments on our scenes: train every run, evaluate, draw.

    python benchmarks/paper/run.py usv_methods              # (a) MPO vs PPO vs MADDPG
    python benchmarks/paper/run.py usv_scenes               # (c) M = 1, 2, 4
    python benchmarks/paper/run.py soccer_methods --budget 4 --jobs 8   # on a cluster node
    python benchmarks/paper/run.py usv_methods --stage figures          # redraw only
    python benchmarks/paper/run.py usv_ablation --stage train --methods no-league  # some runs

An experiment is a YAML file beside this script (``usv_methods.yaml`` ...): methods,
scene counts, seeds and the env-step budget. Stages, each skipping what is done, so a
stopped experiment continues where it stopped:

    train    one ``mpo train --serial`` per (method, M, seed), in runs/paper/<exp>/ (with
             ``distributed: true``: the default distributed ``mpo train``, an embedded
             local Ray per run, and ``scenes: [auto]`` for its default of one scene per CPU)
    eval     ``mpo eval``: each run's attacker (striker) and defender (goalie) against
             the scripted opponents, 1000 episodes; ``mpo crossplay`` on the seed-0 runs
    figures  ``mpo plot curves`` over the seeds, a trajectory plot and a GIF of an episode

Results (JSON, markdown tables, PNG) go to benchmarks/paper/results/<exp>/.

A method's settings are TrainConfig keys (``selector: {enabled: false}``), its own ``steps``
where it has another budget, and ``wallclock_of: <method>``: a budget in wall-clock equal to
that method's run of the same seed and M (its ``wall_seconds``; trained after it).

Run it from the repo root with the project installed (``pip install -e .``): the run
paths in the printed commands and the JSON are relative to the working directory.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
STAGES = ("train", "eval", "figures")
KEYS = {
    "title",
    "env",
    "methods",
    "scenes",
    "seeds",
    "steps",
    "per_scene",
    "steps_per_round",
    "train",
    "crossplay",
    "speed_level",
    "distributed",
}
AUTO = "auto"  # scenes: the default of mpo train (4 serial, one per CPU distributed)


@dataclass(frozen=True)
class Run:
    method: str
    algo: str
    scenes: int
    seed: int
    path: Path
    config: dict[str, Any]
    distributed: bool = False
    wallclock_of: str | None = None  # the method whose wall-clock is this run's budget

    @property
    def label(self) -> str:
        return f"{self.method}-m{self.scenes}-s{self.seed}"

    @property
    def done(self) -> bool:
        return (self.path / "summary.json").exists()


def load_experiment(name: str) -> dict[str, Any]:
    path = HERE / f"{name}.yaml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in HERE.glob("*.yaml")))
        raise SystemExit(f"run.py: no experiment {name!r}; known: {known}")
    exp = yaml.safe_load(path.read_text())
    unknown = set(exp) - KEYS
    if unknown:
        raise SystemExit(f"run.py: {path.name}: unknown keys {sorted(unknown)}")
    exp["name"] = name
    return exp


def plan(exp: dict[str, Any], budget: float, runs_dir: Path) -> list[Run]:
    runs = []
    # seed-major: a stopped experiment has every method (or M) at the first seeds
    for seed, (method, opts), scenes in itertools.product(
        exp["seeds"], exp["methods"].items(), exp["scenes"]
    ):
        opts = dict(opts)
        # a method may take its runs from another experiment (the same settings, trained
        # once): its run folders are that experiment's
        source = opts.pop("runs_from", exp["name"])
        wallclock_of = opts.pop("wallclock_of", None)
        if wallclock_of is not None and wallclock_of not in exp["methods"]:
            raise SystemExit(f"run.py: {method}: wallclock_of {wallclock_of!r} is no method")
        auto = scenes == AUTO
        if auto and exp.get("per_scene"):
            raise SystemExit("run.py: scenes: auto and per_scene do not go together")
        factor = 1 if auto or not exp.get("per_scene") else scenes
        steps = opts.pop("steps", exp["steps"])
        config = {
            **(exp.get("train") or {}),
            "env": exp["env"],
            **opts,  # the method: its algo and any other TrainConfig settings
            "seed": seed,
            "steps": int(steps * budget * factor),
            "eval_episodes": 0,  # the eval stage plays 1000 episodes per side instead
        }
        if not auto:
            config["scenes"] = scenes
        if exp.get("steps_per_round"):
            config["steps_per_round"] = int(exp["steps_per_round"] * factor)
        path = runs_dir / source / f"{method}-m{scenes}-s{seed}"
        runs.append(
            Run(
                method,
                opts["algo"],
                scenes,
                seed,
                path,
                config,
                bool(exp.get("distributed")),
                wallclock_of,
            )
        )
    return runs


def mpo(*args: str) -> list[str]:
    return [sys.executable, "-m", "learner", *args]


def train_one(run: Run) -> tuple[Run, int, float]:
    run.path.mkdir(parents=True, exist_ok=True)
    cfg = run.path.parent / f"{run.label}.yaml"
    cfg.write_text(yaml.safe_dump(run.config, sort_keys=False))
    resume = (run.path / "checkpoints" / "latest.pt").exists()
    cmd = mpo("train", *([] if run.distributed else ["--serial"]), "--no-progress")
    cmd += ["--config", str(cfg)]
    cmd += ["--resume", str(run.path)] if resume else ["--out", str(run.path)]
    start = time.perf_counter()
    with open(run.path.parent / f"{run.label}.log", "a") as log:
        log.write(f"$ {' '.join(cmd[1:])}\n")
        log.flush()
        rc = subprocess.call(
            cmd,
            cwd=ROOT,
            stdout=log,
            stderr=subprocess.STDOUT,
            env={**os.environ, "OMP_NUM_THREADS": "1"},
        )
    return run, rc, time.perf_counter() - start


def check_settings(runs: list[Run]) -> None:
    """A run folder trained before (by this experiment at another budget, or by the one
    its method's ``runs_from`` names) must have had this run's settings."""
    for run in runs:
        cfg = run.path.parent / f"{run.label}.yaml"
        if cfg.exists() and yaml.safe_load(cfg.read_text()) != run.config:
            raise SystemExit(f"train: {cfg} holds other settings than {run.label} here")


def with_wallclock(run: Run, runs: list[Run]) -> Run:
    """``run`` with its time limit: the wall-clock of the run it follows (same seed and M),
    read from that run's summary; ``run`` as it is when it follows none."""
    if run.wallclock_of is None:
        return run
    ref = [
        r for r in runs if (r.method, r.seed, r.scenes) == (run.wallclock_of, run.seed, run.scenes)
    ]
    if not ref or not ref[0].done:
        raise SystemExit(f"train: {run.label} waits for its wallclock_of run")
    summary = json.loads((ref[0].path / "summary.json").read_text())
    seconds = round(float(summary["wall_seconds"]), 1)
    return dataclasses.replace(run, config={**run.config, "time_limit": seconds})


def stage_train(runs: list[Run], jobs: int, everything: list[Run] | None = None) -> None:
    check_settings([r for r in runs if r.wallclock_of is None])  # done ones too
    todo = [r for r in runs if not r.done]
    print(f"train: {len(runs) - len(todo)} of {len(runs)} runs done, {len(todo)} to go")
    # first the runs whose budget is env steps, then those timed by one of them
    for wave in ([r for r in todo if r.wallclock_of is None], [r for r in todo if r.wallclock_of]):
        wave = [with_wallclock(r, everything or runs) for r in wave]
        check_settings(wave)
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            for run, rc, seconds in pool.map(train_one, wave):
                state = "ok" if rc == 0 else f"FAILED (exit {rc}, see {run.label}.log)"
                budget = f"{run.config['steps']:>10,} steps"
                if "time_limit" in run.config:
                    budget += f" or {run.config['time_limit']:.0f} s"
                print(f"  {run.label:<22} {budget}  {seconds:7.0f} s  {state}", flush=True)
    failed = [r.label for r in runs if not r.done]
    if failed:
        raise SystemExit(f"train: runs without a summary: {', '.join(failed)}")


def stage_eval(exp: dict[str, Any], runs: list[Run], out: Path, episodes: int) -> None:
    from report import DUELS, evaluate_runs, load_cache, stored_keys  # beside this script

    trained = [r for r in runs if r.done]
    absent = [r for r in runs if not r.done]
    # a run trained elsewhere (another machine, a removed folder) keeps its stored evaluation
    cache = load_cache(out)
    stored = [r for r in absent if stored_keys(cache, r, DUELS[exp["env"]], episodes)]
    untrained = [r.label for r in absent if r not in stored]
    if stored:
        labels = ", ".join(r.label for r in stored)
        print(f"eval: as evaluated before (their folders are not here): {labels}", flush=True)
    if untrained:  # a method with fewer seeds so far: the table has the runs that exist
        print(f"eval: left out, not trained yet: {', '.join(untrained)}", flush=True)
    if not trained and not stored:
        raise SystemExit("eval: no run is trained yet")
    shown = [r for r in runs if r.done or r in stored]  # in the experiment's order
    evaluate_runs(exp, shown, out, episodes, mpo, stored)


def stage_figures(exp: dict[str, Any], runs: list[Run], out: Path) -> None:
    from report import draw_figures  # beside this script, on its path as Python runs it

    draw_figures(exp, runs, out, mpo)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    known = ", ".join(sorted(p.stem for p in HERE.glob("*.yaml")))
    parser.add_argument("experiment", help=f"the experiment file's name: {known}")
    parser.add_argument("--stage", choices=(*STAGES, "all"), default="all")
    parser.add_argument(
        "--budget",
        type=float,
        default=1.0,
        help="multiply every run's env-step budget (default 1: the experiment file's)",
    )
    parser.add_argument("--jobs", type=int, default=1, help="runs trained at once")
    parser.add_argument(
        "--seeds",
        type=int,
        default=0,
        help="only the experiment's first N seeds (default 0: all; a quick look, or a first "
        "pass that a later call with more seeds extends)",
    )
    parser.add_argument(
        "--methods",
        default="",
        help="comma-separated: only these methods' runs (default: all the experiment's)",
    )
    parser.add_argument("--episodes", type=int, default=1000, help="evaluation episodes")
    parser.add_argument("--runs-dir", type=Path, default=ROOT / "runs" / "paper")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="results folder (default benchmarks/paper/results/<experiment>)",
    )
    args = parser.parse_args(argv)
    if not args.budget > 0 or args.jobs < 1 or args.episodes < 1 or args.seeds < 0:
        parser.error("--budget must be > 0, --jobs and --episodes >= 1, --seeds >= 0")
    exp = load_experiment(args.experiment)
    if args.seeds:
        if args.seeds > len(exp["seeds"]):
            parser.error(f"--seeds: {args.experiment} has {len(exp['seeds'])} seeds")
        exp["seeds"] = exp["seeds"][: args.seeds]
    runs = plan(exp, args.budget, args.runs_dir.resolve())
    to_train = runs
    if args.methods:
        if args.stage != "train":
            parser.error("--methods goes with --stage train (eval and figures take every run)")
        chosen = [m.strip() for m in args.methods.split(",") if m.strip()]
        unknown = sorted(set(chosen) - set(exp["methods"]))
        if unknown:
            known = ", ".join(exp["methods"])
            parser.error(f"--methods: {unknown} not in {args.experiment} ({known})")
        to_train = [r for r in runs if r.method in chosen]
    out = (args.out or HERE / "results" / args.experiment).resolve()
    out.mkdir(parents=True, exist_ok=True)
    stages = STAGES if args.stage == "all" else (args.stage,)
    (out / "experiment.json").write_text(
        json.dumps(
            {
                "experiment": exp,
                "budget": args.budget,
                "episodes": args.episodes,
                "runs": [{"label": r.label, **r.config} for r in runs],
            },
            indent=2,
        )
    )
    for stage in stages:
        if stage == "train":
            stage_train(to_train, args.jobs, runs)
        elif stage == "eval":
            stage_eval(exp, runs, out, args.episodes)
        else:
            stage_figures(exp, runs, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
