"""``mpo export`` and ``mpo serve``, measured. Each number, what it measures:

1. ``parity``: for a Box policy (USV attacker) and a Discrete one (soccer blue striker),
   exported from a run, onnxruntime's deterministic actions against ``NumpyActor``'s over
   10,000 random observations (standard normal x 2) and 1,000 recorded from episodes the
   scripted players play: the max abs error of the actions, of the raw output (mean or
   logits), and the count of observations whose actions differ by more than 1e-5.
2. ``latency``: ``mpo serve EXPORT --replicas 1`` started as a subprocess (its own embedded
   Ray); a client that speaks only the generated stubs (``protos/serve_pb2_grpc``,
   ``grpc.health.v1``) waits for SERVING, then calls ``Act`` one at a time: ``--calls``
   calls of batch 1 and of batch 64 after 50 warm-up calls, p50 / p99 / mean in ms.
3. ``throughput``: ``--clients`` threads calling ``Act`` (batch 1) back to back for
   ``--seconds``, against ``--replicas 1`` and ``--replicas 2``: requests/s.
4. ``episodes``: the served USV attacker plays ``--episodes`` evaluation episodes against
   the scripted defender through ``Act`` (``learner.eval.matchup.play`` with a
   ``RemoteActor``), and ``mpo eval attacker=RUN defender=scripted`` plays the same seeds
   with the numpy actor (``--workers 1``): the success counts and outcomes of both; then
   the same for the served defender against the scripted attacker.

    python benchmarks/serve.py                               # trains two tiny runs first
    python benchmarks/serve.py --usv-run runs/a --soccer-run runs/b --episodes 200

The runs default to two serial runs of 20,000 env steps (about 10 s each). Nothing is
asserted; the table reports each number against its bar, the JSON (``--out``) holds them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import grpc
import numpy as np
from grpc_health.v1 import health_pb2, health_pb2_grpc

from protos import mpo_pb2, serve_pb2, serve_pb2_grpc

ROOT = Path(__file__).resolve().parent.parent
PY = [sys.executable, "-m", "learner"]


def train(env: str, out: Path, steps: int) -> Path:
    subprocess.run(
        [*PY, "train", "--serial", "--env", env, "--steps", str(steps), "--scenes", "2"]
        + ["--eval-episodes", "0", "--no-progress", "--out", str(out)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return out


def parity(run: Path, export: Path, pid: str, env: str) -> dict:
    from learner.eval.matchup import load_side
    from learner.serve.parity import compare, random_observations, recorded_observations
    from learner.serve.policies import PolicySet, read_bundle

    policies = PolicySet(read_bundle(export))
    weights = load_side(str(run)).weights[pid]
    dim = weights.arrays["w0"].shape[0]
    return {
        "random": compare(policies, pid, weights, random_observations(dim)),
        "recorded": compare(policies, pid, weights, recorded_observations(env, pid)),
    }


class Server:
    """``mpo serve`` as a subprocess, stopped with SIGTERM."""

    def __init__(self, export: Path, replicas: int):
        cmd = [*PY, "serve", str(export), "--port", "0", "--replicas", str(replicas)]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, cwd=ROOT)
        for line in self.proc.stdout:
            if line.startswith("serving "):
                self.address = line.split(" on ")[1].split(" ")[0]
                break
        else:
            raise RuntimeError("mpo serve ended before serving")
        self.token = (export / "token").read_text().strip()

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(timeout=120)


def stubs(address: str):
    ch = grpc.insecure_channel(address)
    return ch, serve_pb2_grpc.PolicyStub(ch), health_pb2_grpc.HealthStub(ch)


def request(batch: int, dim: int) -> serve_pb2.ActRequest:
    obs = np.random.default_rng(batch).standard_normal((batch, dim)).astype("<f4")
    tensor = mpo_pb2.Tensor(dtype="float32", shape=list(obs.shape), data=obs.tobytes())
    return serve_pb2.ActRequest(policy="attacker", obs=tensor)


def wait_serving(health, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            reply = health.Check(health_pb2.HealthCheckRequest(service="mpo.v1.Policy"))
            if reply.status == health_pb2.HealthCheckResponse.SERVING:
                return
        except grpc.RpcError:
            pass
        time.sleep(0.2)
    raise TimeoutError("the server never reported SERVING")


def latency(server: Server, batch: int, calls: int, dim: int = 13) -> dict:
    ch, stub, health = stubs(server.address)
    wait_serving(health)
    md = (("authorization", f"Bearer {server.token}"),)
    req = request(batch, dim)
    for _ in range(50):
        stub.Act(req, metadata=md)
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        stub.Act(req, metadata=md)
        times.append(time.perf_counter() - start)
    ch.close()
    ms = np.asarray(times) * 1e3
    return {
        "batch": batch,
        "calls": calls,
        "p50_ms": float(np.percentile(ms, 50)),
        "p99_ms": float(np.percentile(ms, 99)),
        "mean_ms": float(ms.mean()),
    }


def throughput(server: Server, clients: int, seconds: float, dim: int = 13) -> dict:
    md = (("authorization", f"Bearer {server.token}"),)
    counts = [0] * clients
    stop = threading.Event()

    def loop(i: int) -> None:
        ch, stub, health = stubs(server.address)
        wait_serving(health)
        req = request(1, dim)
        while not stop.is_set():
            stub.Act(req, metadata=md)
            counts[i] += 1
        ch.close()

    threads = [threading.Thread(target=loop, args=(i,)) for i in range(clients)]
    for t in threads:
        t.start()
    time.sleep(2.0)  # warm-up
    before, start = sum(counts), time.perf_counter()
    time.sleep(seconds)
    done, elapsed = sum(counts) - before, time.perf_counter() - start
    stop.set()
    for t in threads:
        t.join()
    return {"clients": clients, "seconds": elapsed, "requests": done, "rps": done / elapsed}


def episodes(server: Server, run: Path, learned: str, n: int, seed: int, tmp: Path) -> dict:
    """``learned`` (the served policy) against the other agent scripted, through ``Act``
    and through ``mpo eval`` (numpy actor) on the same seeds."""
    from learner.eval.matchup import Side, load_side, play
    from learner.serve.remote import PolicyClient, RemoteActor

    other = "defender" if learned == "attacker" else "attacker"
    out = tmp / f"eval-{learned}.json"
    subprocess.run(
        [*PY, "eval", f"{learned}={run}", f"{other}=scripted", "--episodes", str(n)]
        + ["--seed", str(seed), "--workers", "1", "--out", str(out)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    evaluated = json.loads(out.read_text())["agents"]
    client = PolicyClient(server.address, server.token)
    sides = {learned: load_side(str(run)), other: Side("scripted")}
    start = time.perf_counter()
    served = play("usv", {}, sides, n, seed, make_actor=lambda pid, _: RemoteActor(client, pid))
    seconds = time.perf_counter() - start
    client.close()
    result = {"learned": learned, "episodes": n, "seed": seed, "served_seconds": seconds}
    for agent in sides:
        s, e = served[agent].summary(), evaluated[agent]
        result[agent] = {
            "served_successes": s["successes"],
            "eval_successes": e["successes"],
            "served_outcomes": s["outcomes"],
            "eval_outcomes": e["outcomes"],
            "identical": s["successes"] == e["successes"] and s["outcomes"] == e["outcomes"],
        }
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--usv-run", type=Path)
    p.add_argument("--soccer-run", type=Path)
    p.add_argument("--steps", type=int, default=20_000, help="env steps of the tiny runs")
    p.add_argument("--calls", type=int, default=1000)
    p.add_argument("--clients", type=int, default=8)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "serve.json")
    args = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="mpo-serve-bench-"))
    usv = args.usv_run or train("usv", tmp / "usv", args.steps)
    soccer = args.soccer_run or train("soccer", tmp / "soccer", args.steps)
    exports = {}
    for name, run in (("usv", usv), ("soccer", soccer)):
        exports[name] = tmp / f"export-{name}"
        subprocess.run([*PY, "export", str(run), "--out", str(exports[name])], check=True)
    results: dict = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "parity": {
            "usv/attacker (Box)": parity(usv, exports["usv"], "attacker", "usv"),
            "soccer/blue_striker (Discrete)": parity(
                soccer, exports["soccer"], "blue_striker", "soccer"
            ),
        },
    }
    server = Server(exports["usv"], replicas=1)
    try:
        results["latency"] = [latency(server, b, args.calls) for b in (1, 64)]
        results["throughput"] = {"1": throughput(server, args.clients, args.seconds)}
        results["episodes"] = [
            episodes(server, usv, learned, args.episodes, args.seed, tmp)
            for learned in ("attacker", "defender")
        ]
    finally:
        server.stop()
    server = Server(exports["usv"], replicas=2)
    try:
        results["throughput"]["2"] = throughput(server, args.clients, args.seconds)
    finally:
        server.stop()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(table(results))
    print(f"written: {args.out}")


def table(r: dict) -> str:
    lines = ["parity (bar: max abs <= 1e-5)", f"{'policy':<32}{'obs':<10}{'action':>12}{'raw':>12}"]
    for name, by in r["parity"].items():
        for source, c in by.items():
            lines.append(
                f"{name:<32}{source:<10}{c['action_max_abs']:12.2e}{c['raw_max_abs']:12.2e}"
                f"  ({c['mismatches']} of {c['observations']} differ)"
            )
    lines.append("Act latency, 1 replica")
    for row in r["latency"]:
        lines.append(
            f"  batch {row['batch']:>3}: p50 {row['p50_ms']:.2f} ms  p99 {row['p99_ms']:.2f} ms"
        )
    for replicas, t in r["throughput"].items():
        lines.append(f"requests/s, {replicas} replica(s), {t['clients']} clients: {t['rps']:.0f}")
    for e in r["episodes"]:
        a = e[e["learned"]]
        lines.append(
            f"{e['episodes']} episodes, served {e['learned']} vs scripted: "
            f"{a['served_successes']} successes, mpo eval {a['eval_successes']}, outcomes "
            f"{a['served_outcomes']} vs {a['eval_outcomes']} (identical: {a['identical']}; "
            f"{e['served_seconds']:.0f} s)"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    main()
