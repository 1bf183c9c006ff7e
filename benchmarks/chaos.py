"""The chaos benchmark: a distributed run on a local multi-node Ray cluster while scene
workers, the learner and a whole node are killed at seeded random times, beside an
undisturbed run of the same seed and budget.

    python benchmarks/chaos.py                              # 15 minutes each, seed 0
    python benchmarks/chaos.py --minutes 3 --scene-kills 2  # a quick look

Run it from the repository root (the project installed). The cluster is its own, started
with ``ray start`` on this machine (``benchmarks/local_cluster.py``, its own temp dirs
and ports, ended by PID at the end): a head (resource ``scenes``: 2, where the job's driver
runs), and nodes ``b`` and ``c`` (``learner``: 1, ``scenes``: 2 each). Both runs are
``ray job submit -- mpo train --address auto --time-limit SECONDS --eval-episodes E`` with
``--scenes 4`` and the defaults otherwise; the undisturbed one runs first.

Faults, drawn from ``--seed`` (kinds shuffled, times uniform in the run's middle, at least
``--gap`` seconds apart), each a SIGKILL by PID:

- ``scene``: one scene worker's process (drawn among the workers ``mpo status`` places).
  Recovered when the learner's status shows that worker with a new process.
- ``learner``: the learner actor's process. Recovered when a learner answers again with
  a new process (the driver restarts it from the last checkpoint,
  ``runtime.learner_max_restarts``).
- ``node``: every process of the node that holds the learner (its raylet, agents and
  workers; a machine that loses power): the learner starts again on the other learner
  node and the node's scene workers are placed on the nodes left. Recovered when the
  learner answers from another node and every scene worker is placed off the dead one.

Afterwards: the accounting identity of each run (episodes received = trained + stale +
rejected + duplicate + overflow + buffered; lost ones are partial episodes, counted
apart), the episodes and env steps lost, recovery seconds per kind (median, max), and the
final evaluation of both runs against the scripted players (``--eval-episodes`` per side,
Wilson 95 % intervals). Prints a table and writes JSON (``--out``); nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

from local_cluster import TwoNodes, three_nodes

from learner.contract.client import ADDRESS_FILE, OPERATOR_TOKEN_FILE, LearnerClient
from learner.eval.matchup import wilson

ROOT = Path(__file__).resolve().parents[1]

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "chaos.json"
SCENES = 4
KINDS = ("scene", "learner", "node")


def schedule(args: argparse.Namespace) -> list[dict]:
    """The faults: kinds shuffled and times drawn from ``args.seed``, in the middle of the
    run (after a tenth of it, before the last fifth), at least ``args.gap`` s apart."""
    rng = random.Random(args.seed)
    kinds = ["scene"] * args.scene_kills + ["learner"] * args.learner_kills
    kinds += ["node"] * args.node_kills
    rng.shuffle(kinds)
    seconds = args.minutes * 60
    lo, hi = 0.1 * seconds, 0.8 * seconds
    if len(kinds) > 1 and (hi - lo) / (len(kinds) - 1) < args.gap:
        raise SystemExit(f"chaos: {len(kinds)} faults {args.gap:g} s apart do not fit")
    while True:
        times = sorted(rng.uniform(lo, hi) for _ in kinds)
        if all(b - a >= args.gap for a, b in zip(times, times[1:], strict=False)):
            return [{"kind": k, "at": round(t, 1)} for k, t in zip(kinds, times, strict=True)]


class Watch:
    """The run's learner as ``mpo status`` sees it: its address file is read again at
    every call, so a restarted learner is found."""

    def __init__(self, run: Path):
        self.run = run

    def status(self) -> dict | None:
        try:
            address = (self.run / ADDRESS_FILE).read_text().strip()
            token = (self.run / OPERATOR_TOKEN_FILE).read_text().strip()
            client = LearnerClient(address, token)
            try:
                s = client.status(timeout=3)
            finally:
                client.close()
        except Exception:  # not up yet, restarting, or gone: no reading
            return None
        return {
            "env_steps": s.env_steps,
            "placement": {k: (p.node_id, p.pid) for k, p in s.placement.items()},
            "episodes": {w.worker_id: w.episodes for w in s.workers},
        }

    def wait(self, check, timeout: float, every: float = 0.25) -> float | None:
        """Seconds until ``check(status)`` holds (None after ``timeout``)."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            s = self.status()
            if s is not None and check(s):
                return time.monotonic() - t0
            time.sleep(every)
        return None


def node_of(cluster: TwoNodes, pid: int, temps: dict[str, Path]) -> str | None:
    """The name of the node (``b``, ``c``) whose processes include ``pid``."""
    for name, temp in temps.items():
        if pid in {p.pid for p in cluster.processes(temp)}:
            return name
    return None


def inject(fault: dict, watch: Watch, cluster: TwoNodes, temps: dict, rng, timeout: float):
    """Carry out one fault and time its recovery; fills ``fault`` in."""
    s = watch.status()
    if s is None:
        fault.update(skipped="no status to aim at")
        return
    place = s["placement"]
    learner_node, learner_pid = place["learner"]
    if fault["kind"] == "scene":
        worker = rng.choice(sorted(k for k in place if k != "learner"))
        pid = place[worker][1]
        os.kill(pid, signal.SIGKILL)
        fault.update(target=worker, pid=pid)
        seconds = watch.wait(lambda s: s["placement"].get(worker, (None, pid))[1] != pid, timeout)
    elif fault["kind"] == "learner":
        os.kill(learner_pid, signal.SIGKILL)
        fault.update(target="learner", pid=learner_pid)
        seconds = watch.wait(lambda s: s["placement"]["learner"][1] != learner_pid, timeout)
    else:
        name = node_of(cluster, learner_pid, temps)
        if name is None:
            fault.update(skipped="the learner's node is not a worker node")
            return
        doomed = [k for k, (node, _) in place.items() if node == learner_node]
        killed = cluster.kill_node(temps.pop(name))
        fault.update(target=f"node {name}", processes=killed, workers=sorted(doomed))

        def moved(s: dict) -> bool:
            scenes = [v for k, v in s["placement"].items() if k != "learner"]
            off = all(node != learner_node for node, _ in scenes)
            return s["placement"]["learner"][0] != learner_node and off and len(scenes) >= SCENES

        seconds = watch.wait(moved, timeout)
    fault["recovery_seconds"] = None if seconds is None else round(seconds, 1)


def one_run(args, cluster: TwoNodes, run: Path, faults: list[dict]) -> dict:
    """``mpo train`` on the cluster for ``args.minutes``, the faults injected on time."""
    submit = cluster.submit_train(
        f"--time-limit={args.minutes * 60:g}",
        "--steps=1000000000",
        f"--scenes={SCENES}",
        f"--seed={args.seed}",
        f"--eval-episodes={args.eval_episodes}",
        f"--out={run}",
    )
    watch, temps = Watch(run), {"b": cluster.root / "b", "c": cluster.third}
    rng = random.Random(args.seed + 1)
    try:
        up = watch.wait(lambda s: len(s["placement"]) == SCENES + 1, 300)
        if up is None:
            raise SystemExit("chaos: the run never placed every process")
        t0 = time.monotonic()
        for fault in faults:
            while time.monotonic() - t0 < fault["at"] and submit.poll() is None:
                time.sleep(0.2)
            if submit.poll() is not None:
                fault.update(skipped="the run had ended")
                continue
            print(f"  {time.monotonic() - t0:6.0f} s  {fault['kind']} ...", flush=True)
            inject(fault, watch, cluster, temps, rng, args.recovery_timeout)
            print(f"          {fault}", flush=True)
        out, _ = submit.communicate(timeout=args.minutes * 60 + 1800)
    finally:
        if submit.poll() is None:
            submit.kill()
            submit.communicate()
    if submit.returncode != 0:
        raise SystemExit(f"chaos: mpo train failed:\n{out[-4000:]}")
    return json.loads((run / "summary.json").read_text())


def accounting(summary: dict) -> dict:
    c = summary["counts"]
    parts = ("trained", "stale", "rejected", "duplicate", "overflow", "buffered")
    restarts = summary.get("learner_restarts") or []
    return {
        "env_steps": summary["env_steps"],
        "episodes_received": c["episodes_received"],
        "identity_holds": c["episodes_received"] == sum(c[f"episodes_{p}"] for p in parts),
        **{f"episodes_{p}": c[f"episodes_{p}"] for p in (*parts, "lost", "abandoned")},
        "learner_restarts": len(restarts),
        "env_steps_lost_at_restarts": sum(r.get("env_steps_lost", 0) for r in restarts),
        "episodes_lost_at_restarts": sum(r.get("episodes_lost", 0) for r in restarts),
        "failed_workers": sorted(summary.get("failed_workers") or {}),
        "eval": {
            agent: {
                "successes": r["successes"],
                "episodes": r["episodes"],
                "rate": r["success_rate"],
                "wilson95": list(wilson(r["successes"], r["episodes"])),
            }
            for agent, r in (summary.get("trained") or {}).items()
        },
    }


def recovery_table(faults: list[dict]) -> dict:
    out = {}
    for kind in KINDS:
        times = [f["recovery_seconds"] for f in faults if f["kind"] == kind and "target" in f]
        done = [t for t in times if t is not None]
        out[kind] = {
            "injected": len(times),
            "recovered": len(done),
            "median_s": round(statistics.median(done), 1) if done else None,
            "max_s": max(done) if done else None,
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=15.0, help="each run's time limit")
    parser.add_argument("--seed", type=int, default=0, help="the runs' seed and the faults'")
    parser.add_argument("--scene-kills", type=int, default=6)
    parser.add_argument("--learner-kills", type=int, default=1)
    parser.add_argument("--node-kills", type=int, choices=(0, 1), default=1)
    parser.add_argument("--gap", type=float, default=45.0, help="least seconds between faults")
    parser.add_argument("--recovery-timeout", type=float, default=180.0)
    parser.add_argument("--eval-episodes", type=int, default=1000)
    parser.add_argument("--skip-undisturbed", action="store_true")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    if args.learner_kills + args.node_kills > 3:
        parser.error("at most 3 learner restarts (runtime.learner_max_restarts)")
    faults = schedule(args)
    work = Path(os.environ.get("TMPDIR", "/tmp")) / f"mpo-chaos-{os.getpid()}"
    results: dict = {"faults": faults}
    for name in ("undisturbed", "disturbed"):
        if name == "undisturbed" and args.skip_undisturbed:
            continue
        with three_nodes("c", {"learner": 1, "scenes": 2}) as cluster:
            print(f"{name}: {args.minutes:g} min" + (f", {len(faults)} faults" if faults else ""))
            summary = one_run(args, cluster, work / name, faults if name == "disturbed" else [])
            results[name] = accounting(summary)
            results[name]["processes_left"] = len(cluster.stop())
    results["recovery"] = recovery_table(faults)
    results["setup"] = {
        "minutes": args.minutes,
        "seed": args.seed,
        "scenes": SCENES,
        "nodes": "head (scenes 2), b and c (learner 1, scenes 2)",
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
        "commit": subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip(),
        "date": time.strftime("%Y-%m-%d"),
    }
    print_table(results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


def print_table(results: dict) -> None:
    print(f"\n{'fault':<10}{'injected':>9}{'recovered':>10}{'median s':>10}{'max s':>8}")
    for kind, r in results["recovery"].items():
        med = "-" if r["median_s"] is None else f"{r['median_s']:.1f}"
        mx = "-" if r["max_s"] is None else f"{r['max_s']:.1f}"
        print(f"{kind:<10}{r['injected']:>9}{r['recovered']:>10}{med:>10}{mx:>8}")
    runs = [n for n in ("undisturbed", "disturbed") if n in results]
    print(f"\n{'':<30}" + "".join(f"{n:>22}" for n in runs))
    keys = ("env_steps", "episodes_received", "identity_holds", "episodes_lost",
            "episodes_stale", "learner_restarts", "env_steps_lost_at_restarts")  # fmt: skip
    for key in keys:
        print(f"{key:<30}" + "".join(f"{str(results[n][key]):>22}" for n in runs))
    for agent in results[runs[-1]]["eval"]:
        cells = []
        for n in runs:
            e = results[n]["eval"][agent]
            lo, hi = e["wilson95"]
            cells.append(f"{100 * e['rate']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]")
        print(f"{agent + ' vs scripted':<30}" + "".join(f"{c:>22}" for c in cells))


if __name__ == "__main__":
    sys.exit(main())
