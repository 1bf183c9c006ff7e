"""How long the distributed run takes to get over a fault, and what the fault costs.

    python benchmarks/faults.py                       # USV, 2 scenes, 5 kills 20 s apart
    python benchmarks/faults.py --env tests.support.toy_env:WalkEnv --kills 3 --every 10

Run it from the repo root (the project installed, ``pip install -e .``): an env named
``module:callable`` such as the toy walk scene in ``tests/support/`` is imported from the
working directory, here and in the Ray workers.

1. Scene worker restarts: a training run (embedded Ray) whose scene workers are SIGKILLed
   in turn every ``--every`` seconds. Per kill: seconds from the SIGKILL until Ray's new
   process answers a call (``actor_back``) and until the learner has the new process's
   first episode (``first_episode``; that is also when the learner sees the new
   incarnation, i.e. its re-registration: a worker registers with its first push), the
   episodes lost (the learner's ``episodes_lost`` count), and the longest the learner
   waited for a round while it ran.
2. Learner resume: ``mpo train`` in a subprocess, its learner actor SIGKILLed after a
   checkpoint, then ``mpo train --resume``: seconds from the start of that process until
   the new learner serves (``learner_up``) and until its first new update
   (``first_update``); and, in this process, the time to load the checkpoint
   (``torch.load`` and ``load_state_dict``) and to write it.

Prints a table and writes JSON (default ``benchmarks/results/faults.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import ray
import yaml

from learner.app.job import Job
from learner.contract.client import LearnerClient
from learner.contract.config import TrainConfig
from learner.service.ray_init import init_ray
from learner.service.rundir import RunDir, atomic_torch_save

# the repo root: the working directory and PYTHONPATH of the ``mpo train`` subprocesses
ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "faults.json"


def config(args: argparse.Namespace) -> TrainConfig:
    return TrainConfig.from_dict(
        {
            "env": args.env,
            "scenes": args.scenes,
            "steps": 10**12,
            "eval_episodes": 0,
            "checkpoint_every": 1,
            "steps_per_round": args.steps_per_round,
        }
    ).with_algo_defaults()


def until(check, timeout: float, what: str, every: float = 0.05):
    deadline = time.monotonic() + timeout
    while not (value := check()):
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what}: nothing after {timeout:.0f}s")
        time.sleep(every)
    return value


def data_waits(run: Path) -> list[float]:
    """Seconds the learner waited for each round (time between updates less the update)."""
    rows = RunDir(run, tensorboard=False).metrics()
    return [
        b["time"] - a["time"] - b["charts/update_seconds"]
        for a, b in zip(rows, rows[1:], strict=False)
    ]


# -- 1. scene worker restarts --------------------------------------------------------------
def kill_and_time(job: Job, scene_id: int, timeout: float = 300.0) -> dict:
    """SIGKILL one scene worker; time its return."""
    name = f"scene-{scene_id}"
    handle = job.workers[scene_id]
    before = job.status()
    old_pid = ray.get(handle.stats.remote(), timeout=60)["pid"]
    restarts = before["workers"][name]["restarts"]
    os.kill(old_pid, signal.SIGKILL)  # a worker of our own job
    killed = time.monotonic()
    back = first = None
    ref = handle.stats.remote()
    while back is None or first is None:
        if time.monotonic() - killed > timeout:
            raise TimeoutError(f"{name} did not come back in {timeout:.0f}s")
        if back is None and ray.wait([ref], timeout=0)[0]:
            try:
                if ray.get(ref)["pid"] != old_pid:
                    back = time.monotonic() - killed
            except ray.exceptions.RayActorError:
                pass  # the call reached the dead process: ask the next one
            if back is None:
                ref = handle.stats.remote()
        s = job.status()
        if first is None and s["workers"][name]["restarts"] > restarts:
            first = time.monotonic() - killed
        time.sleep(0.02)
    return {
        "worker": name,
        "actor_back_seconds": back,
        "first_episode_seconds": first,
        "lost": s["episodes_lost"] - before["episodes_lost"],
    }


def worker_restarts(args: argparse.Namespace, run: Path) -> dict:
    cfg = config(args)
    started = init_ray(None)
    job = Job(cfg, run, resume=False)
    kills = []
    try:
        until(lambda: job.status()["version"] >= 2, 600, "two updates")
        for k in range(args.kills):
            time.sleep(args.every)
            kills.append(kill_and_time(job, k % cfg.scenes))
            print(f"  kill {k + 1}: {kills[-1]}", flush=True)
        time.sleep(args.every)  # a while on the mended job, to see the learner keep pace
        end = job.shutdown()
    finally:
        if started:
            ray.shutdown()
    status = end["status"]
    waits = data_waits(run)
    return {
        "kills": kills,
        "episodes_lost": status["episodes_lost"],
        # episodes a killed process had finished but not pushed, and its next process did
        # not play again (a gap in a worker's episode indices): 0 when only partials are lost
        "finished_episodes_missing": sum(
            w["next_episode_index"] - w["episodes"] for w in status["workers"].values()
        ),
        "updates": status["version"],
        "longest_wait_seconds": max(waits) if waits else 0.0,  # for a round, between updates
        "median_wait_seconds": statistics.median(waits) if waits else 0.0,
    }


# -- 2. learner resume ---------------------------------------------------------------------
def mpo(*argv: str) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return subprocess.Popen(
        [sys.executable, "-m", "learner", *argv, "--no-progress"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def address(run: Path) -> str | None:
    path = run / "learner_address"
    return path.read_text().strip() if path.exists() else None


def checkpoint_costs(run: Path, cfg: TrainConfig, repeats: int = 5) -> dict:
    """Load and write the run's latest checkpoint here, as the learner does on resume."""
    from learner.algo.factory import make_algorithm
    from learner.contract.problem import build_problem

    rundir = RunDir(run, tensorboard=False)
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    loads, writes = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            t0 = time.perf_counter()
            state = rundir.load_checkpoint()
            algo.load_state_dict(state["algo"])
            loads.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            atomic_torch_save(state, Path(tmp) / "latest.pt")
            writes.append(time.perf_counter() - t0)
    return {
        "checkpoint_bytes": rundir.latest_checkpoint().stat().st_size,
        "load_seconds": statistics.median(loads),
        "write_seconds": statistics.median(writes),
    }


def learner_resume(args: argparse.Namespace, run: Path) -> dict:
    cfg = config(args)
    path = run.parent / "faults-config.yaml"
    path.write_text(yaml.safe_dump(cfg.to_dict()))
    first = mpo("train", "--config", str(path), "--out", str(run))
    try:
        client = LearnerClient(until(lambda: address(run), 600, "a learner"), read_token(run))
        until(lambda: client.status().version >= 2, 900, "two updates", every=0.2)
        pid = client.status().placement["learner"].pid
        client.close()
        os.kill(pid, signal.SIGKILL)  # the learner actor of our own subprocess
        first.wait(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
    saved = RunDir(run, tensorboard=False).load_checkpoint()
    version = saved["algo"]["version"]
    (run / "learner_address").unlink()
    more = saved["counters"]["env_steps"] + 2 * cfg.steps_per_round
    t0 = time.monotonic()
    second = mpo("train", "--resume", str(run), "--steps", str(more))
    try:
        until(lambda: address(run), 600, "the resumed learner", every=0.01)
        up = time.monotonic() - t0
        until(
            lambda: any(r["updates"] > version for r in RunDir(run, tensorboard=False).metrics()),
            900,
            "the first update after the resume",
        )
        first_update = time.monotonic() - t0
        second.wait(timeout=900)
    finally:
        if second.poll() is None:
            second.kill()
    return {
        "resumed_version": version,
        "learner_up_seconds": up,
        "first_update_seconds": first_update,
        "resume_exit_code": second.returncode,
        **checkpoint_costs(run, cfg),
    }


def read_token(run: Path) -> str:
    return (run / "token").read_text().strip()


def table(r: dict) -> str:
    kills = r["workers"]["kills"]
    back = [k["actor_back_seconds"] for k in kills]
    first = [k["first_episode_seconds"] for k in kills]
    lost = [k["lost"] for k in kills]
    res = r["learner"]

    def spread(xs):
        return f"{statistics.median(xs):6.2f} median, {min(xs):.2f}-{max(xs):.2f}"

    w = r["workers"]
    mib = res["checkpoint_bytes"] / 2**20
    rows = [
        (
            f"scene worker restart: SIGKILL -> a call to it answers again ({len(kills)} kills)",
            spread(back),
        ),
        ("scene worker restart: SIGKILL -> its first episode at the learner", spread(first)),
        ("  (that is its re-registration: the learner sees the new incarnation)", ""),
        ("episodes lost per kill (learner's episodes_lost)", str(lost)),
        ("finished episodes missing after all kills", str(w["finished_episodes_missing"])),
        ("longest learner wait for a round during the kills", f"{w['longest_wait_seconds']:6.2f}"),
        ("learner resume: process start -> learner serves", f"{res['learner_up_seconds']:6.2f}"),
        (
            "learner resume: process start -> first new update",
            f"{res['first_update_seconds']:6.2f}",
        ),
        (
            f"checkpoint load, {mib:.1f} MiB (torch.load + load_state_dict)",
            f"{res['load_seconds']:6.3f}",
        ),
        ("checkpoint write (temp file, fsync, rename)", f"{res['write_seconds']:6.3f}"),
    ]
    width = max(len(a) for a, _ in rows)
    lines = [f"{'fault / step':<{width}}  seconds (or count)", "-" * (width + 28)]
    lines += [f"{a:<{width}}  {b}" for a, b in rows]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="usv")
    parser.add_argument("--scenes", type=int, default=2)
    parser.add_argument("--steps-per-round", type=int, default=4096)
    parser.add_argument("--kills", type=int, default=5)
    parser.add_argument("--every", type=float, default=20.0, help="seconds between kills")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="mpo-faults-") as tmp:
        print("1. scene worker restarts", flush=True)
        workers = worker_restarts(args, Path(tmp) / "restarts")
        print("2. learner resume", flush=True)
        learner = learner_resume(args, Path(tmp) / "resume")
    report = {
        "config": {k: v for k, v in vars(args).items() if k != "out"},
        "workers": workers,
        "learner": learner,
        "machine": {
            "python": platform.python_version(),
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "load_average": os.getloadavg(),
        },
    }
    print()
    print(table(report))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
