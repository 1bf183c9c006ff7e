"""The learner's door under load: ``--streams`` scene streams on loopback push episodes as
fast as they can for ``--seconds``, a fraction ``--invalid`` of them bad, while the learner
trains. Does its memory stay bounded, and what gets through?

What runs where:

- this process: the learner as a run has it, ``serve()`` over a ``LearnerCore`` of the toy
  walk scene (``tests/support/toy_env.py``, episodes of at most 8 steps, under 1 kB), PPO
  updating on each round in its own thread (``train_forever``; not ``ingest_only``), the
  buffer bounded by ``runtime.buffer_rounds`` (default 1.25 rounds of ``--round`` steps);
- ``--procs`` pusher processes sharing the streams. Each stream is a scene worker's pair of
  calls (``scene_workers/client.py``) on its own connection: a weights stream, whose version
  stamps the episodes, and a push stream sending recorded episodes with the stream's
  worker id and episode index, no env stepping in between. Flow control as a scene worker
  has it: with ``--credits on`` the weights stream asks for credits and the stream sends
  an episode only once the learner has promised room for it (``Weights.credit``,
  ``learner/service/credits.py``), waiting otherwise; with ``--credits off`` (the protocol
  before credits) its ``buffer_full`` notice pauses the stream until the next version, and
  episodes that find the buffer full are refused as overflow. ``both`` (the default) runs
  off, then on, and prints what each threw away.

Waste: the env steps of the valid episodes the learner threw away, stale (acted by weights
more than ``max_policy_lag`` versions old) or overflow (refused, the buffer full), over all
valid env steps sent. The streams play no env here, so a thrown-away episode costs nothing
but its bytes; in a run each is an episode a scene played for nothing.

An invalid message ends its call (the learner aborts it), so a stream sends the valid
episodes of a call and then, with probability ``--invalid`` per message, one invalid
message of seven kinds in turn, each with the status and counted reason it must get:
NaN obs (``not_finite``), a version from the future, an unknown policy, truncated obs
bytes (``bad_size``), truncated message bytes (``undecodable``), an episode over
``max_episode_bytes`` (``too_large``, RESOURCE_EXHAUSTED) and a wrong token (a call of its
own, ``unauthenticated``, UNAUTHENTICATED). Every 0.5 s this process samples its resident
memory (VmRSS) and the buffer.

    python benchmarks/load_streams.py                     # 32 streams, 30 s, 10 % invalid
    python benchmarks/load_streams.py --credits on --streams 8 --seconds 5 --out load.json

Run it from the repo root (the project installed, ``pip install -e .``): the toy walk
scene ``tests.support.toy_env:WalkEnv`` is imported from the working directory.

Prints a table and writes JSON (``--out``); nothing is asserted here (``tests/learner/
service/test_load.py`` runs the same code for a few seconds and asserts the bounds and the counts).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import queue
import random
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import grpc
import numpy as np

# the pusher processes import this module too: they need the protos and grpc only, so
# the learner's modules (torch) are imported where the learner is built
from protos import mpo_pb2 as pb

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "load_streams.json"
TOY = "tests.support.toy_env:WalkEnv"
PUSH = "/mpo.v1.Learner/PushEpisodes"
WEIGHTS = "/mpo.v1.Learner/StreamWeights"
TOKEN = "load-token"
MAX_EPISODE_BYTES = 64 * 1024
MAX_EPISODE_STEPS = 8  # the toy walk scene's episode limit
INVALID_KINDS = (
    "not_finite",
    "future_version",
    "unknown_policy",
    "bad_size",
    "undecodable",
    "too_large",
    "unauthenticated",
)


def expected_status(kind: str) -> grpc.StatusCode:
    return {
        "too_large": grpc.StatusCode.RESOURCE_EXHAUSTED,
        "unauthenticated": grpc.StatusCode.UNAUTHENTICATED,
    }.get(kind, grpc.StatusCode.INVALID_ARGUMENT)


def rss_mib() -> float:
    """This process's resident memory, from /proc (Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def invalid_messages(template: bytes) -> dict[str, bytes]:
    """One message of each kind but ``unauthenticated`` (a valid episode, a wrong token),
    made from a valid episode."""

    def mutated(change) -> bytes:
        m = pb.Episode.FromString(template)
        change(m)
        return m.SerializeToString()

    def nan_obs(m):
        t = m.trajectories[0]
        if t.HasField("columns"):  # packed: obs follows the actions (wire.Columns)
            c = t.columns
            start = 4 * c.steps * c.action_dim if c.action_dim else 8 * c.steps
            n = c.steps * c.obs_dim
            nan = np.full(n, np.nan, np.float32).tobytes()
            c.data = c.data[:start] + nan + c.data[start + 4 * n :]
        else:
            t.obs.data = np.full(len(t.obs.data) // 4, np.nan, np.float32).tobytes()

    def short(m):
        t = m.trajectories[0]
        (t.columns if t.HasField("columns") else t.obs).data = b"\0" * 5

    return {
        "not_finite": mutated(nan_obs),
        "future_version": mutated(lambda m: setattr(m.trajectories[0], "version", 10**12)),
        "unknown_policy": mutated(lambda m: setattr(m.trajectories[1], "policy_id", "nobody")),
        "bad_size": mutated(short),
        "undecodable": template[: len(template) // 2],
        "too_large": mutated(
            lambda m: setattr(m.trajectories[0], "outcome", "x" * (MAX_EPISODE_BYTES + 1))
        ),
        "unauthenticated": template,
    }


def _steps(t: pb.AgentTrajectory) -> int:
    """A trajectory's steps, packed (``Columns``) or as tensors."""
    return t.columns.steps if t.HasField("columns") else t.rewards.shape[0]


# -- the pushers --------------------------------------------------------------
class Stream:
    """One scene's weights stream and push stream, sending recorded episodes."""

    def __init__(
        self,
        index: int,
        address: str,
        metadata: tuple,
        wrong_metadata: tuple,
        templates: list[bytes],
        invalid: dict[str, bytes],
        fraction: float,
        seed: int,
        credits: bool = True,
    ):
        self.worker_id = f"load-{index}"
        self.index = index
        self.channel = grpc.insecure_channel(
            address,
            options=[
                ("grpc.use_local_subchannel_pool", 1),  # a connection of its own, as a scene's
                ("grpc.max_send_message_length", 4 * MAX_EPISODE_BYTES),
            ],
        )
        self.push = self.channel.stream_unary(PUSH, None, pb.PushSummary.FromString)
        self.weights = self.channel.unary_stream(
            WEIGHTS, pb.WeightsRequest.SerializeToString, pb.Weights.FromString
        )
        self.metadata, self.wrong_metadata = metadata, wrong_metadata
        self.episodes = [pb.Episode.FromString(t) for t in templates]
        # env steps of each, as Episode.num_steps counts them: the longest trajectory
        self.steps = [max(map(_steps, m.trajectories)) for m in self.episodes]
        incarnation = f"{os.getpid()}-{index}"
        for m in self.episodes:
            m.worker_id, m.incarnation = self.worker_id, incarnation
        self.invalid, self.fraction = invalid, fraction
        self.rng = random.Random(seed)
        self.cond = threading.Condition()
        self.version, self.paused_at = -1, None
        self.credits = credits
        self.credit_until: int | None = None  # with credits: may send indexes below it
        self.next_index = 0
        self.stats: dict[str, Any] = {
            "valid_sent": 0,
            "valid_steps_sent": 0,
            "invalid_sent": Counter(),
            "refused": Counter(),
            # from the replies of the calls that ended well (a refused call has no reply)
            "reply_accepted": 0,
            "reply_overflow": 0,
            "reply_stale": 0,
            "pauses": 0,
            "paused_seconds": 0.0,
            "credit_waits": 0,
            "credit_wait_seconds": 0.0,
            "calls": 0,
            "errors": Counter(),
        }

    def _weights_loop(self, call) -> None:
        try:
            for msg in call:
                with self.cond:
                    if msg.HasField("credit"):
                        self.credit_until = msg.credit.until
                    if msg.buffer_full:
                        self.paused_at = msg.version
                        self.stats["pauses"] += 1
                    else:
                        self.version = msg.version
                    self.cond.notify_all()
        except grpc.RpcError as err:
            if err.code() != grpc.StatusCode.CANCELLED:
                self.stats["errors"][f"weights {err.code().name}"] += 1

    def _wait_to_send(self, deadline: float) -> bool:
        """Wait for weights, and while paused for a newer version (with credits: until the
        next episode is promised); False at the deadline."""
        if self.credits:
            return self._wait_for_credit(deadline)
        with self.cond:
            since = time.monotonic()
            while self.version < 0 or (
                self.paused_at is not None and self.version <= self.paused_at
            ):
                if time.monotonic() >= deadline:
                    break
                self.cond.wait(min(deadline - time.monotonic(), 0.1))
            if self.paused_at is not None:
                self.stats["paused_seconds"] += time.monotonic() - since
                self.paused_at = None
            return self.version >= 0 and time.monotonic() < deadline

    def _wait_for_credit(self, deadline: float) -> bool:
        with self.cond:
            since, waited = time.monotonic(), False
            while self.version < 0 or (self.credit_until or 0) <= self.next_index:
                if time.monotonic() >= deadline:
                    break
                waited = True
                self.cond.wait(min(deadline - time.monotonic(), 0.1))
            if waited:
                self.stats["credit_waits"] += 1
                self.stats["credit_wait_seconds"] += time.monotonic() - since
            return time.monotonic() < deadline

    def _valid(self) -> bytes:
        self.stats["valid_steps_sent"] += self.steps[self.next_index % len(self.episodes)]
        m = self.episodes[self.next_index % len(self.episodes)]
        m.episode_index = self.next_index
        for traj in m.trajectories:
            traj.version = self.version
        self.next_index += 1
        return m.SerializeToString()

    def _messages(self, valid: int, bad: str | None, deadline: float):
        for _ in range(valid):
            if not self._wait_to_send(deadline):
                return
            data = self._valid()
            self.stats["valid_sent"] += 1
            yield data
        if bad is not None and time.monotonic() < deadline:
            self.stats["invalid_sent"][bad] += 1
            yield self.invalid[bad]

    def _call(self, messages, metadata, bad: str | None, counted: bool = False) -> None:
        """One push call; ``bad``: the invalid kind it may end with (``counted``: already
        counted as sent, before the call)."""
        self.stats["calls"] += 1
        sent_bad = self.stats["invalid_sent"][bad] - int(counted) if bad else 0
        try:
            reply = self.push(messages, metadata=metadata, timeout=600)
        except grpc.RpcError as err:
            reason = (err.details() or "").split(":", 1)[0]
            if bad is not None and reason == bad and err.code() == expected_status(bad):
                self.stats["refused"][reason] += 1
            else:
                self.stats["errors"][f"push {err.code().name} {reason}"] += 1
            return
        self.stats["reply_accepted"] += reply.accepted
        self.stats["reply_overflow"] += reply.overflow
        self.stats["reply_stale"] += reply.stale
        if bad is not None and self.stats["invalid_sent"][bad] > sent_bad:
            self.stats["errors"][f"accepted {bad}"] += 1

    def run(self, seconds: float) -> dict[str, Any]:
        deadline = time.monotonic() + seconds
        request = pb.WeightsRequest(worker_id=self.worker_id, have_version=-1, credits=self.credits)
        call = self.weights(request, metadata=self.metadata)
        listener = threading.Thread(target=self._weights_loop, args=(call,), daemon=True)
        listener.start()
        turn = self.index  # the invalid kinds in turn, each stream from its own
        while time.monotonic() < deadline:
            valid = 0  # valid messages before the next invalid one
            while self.rng.random() >= self.fraction:
                valid += 1
            bad = INVALID_KINDS[turn % len(INVALID_KINDS)]
            turn += 1
            if bad == "unauthenticated":  # the token goes with the call: a call of its own
                self._call(self._messages(valid, None, deadline), self.metadata, None)
                if time.monotonic() < deadline:
                    # the learner refuses the call at its start, whether its message left or
                    # not: the call is what counts (counted in the generator, a deadline
                    # passing in between once left the learner one refusal ahead)
                    self.stats["invalid_sent"][bad] += 1
                    self._call(iter([self.invalid[bad]]), self.wrong_metadata, bad, counted=True)
            else:
                self._call(self._messages(valid, bad, deadline), self.metadata, bad)
        call.cancel()
        listener.join(timeout=5)
        self.channel.close()
        return self.stats


def pusher(streams: list[int], setup: dict[str, Any], ready, go, results) -> None:
    """A pusher process: one thread per stream, all starting when ``go`` is set."""
    objs = [
        Stream(
            i,
            setup["address"],
            setup["metadata"],
            setup["wrong_metadata"],
            setup["templates"],
            setup["invalid"],
            setup["fraction"],
            setup["seed"] * 1000 + i,
            setup["credits"],
        )
        for i in streams
    ]
    ready.release()
    go.wait()
    out: list[dict[str, Any]] = [{}] * len(objs)

    def run(k: int) -> None:
        out[k] = objs[k].run(setup["seconds"])

    threads = [threading.Thread(target=run, args=(k,)) for k in range(len(objs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    results.put(_merge(out))


def _merge(stats: list[dict[str, Any]]) -> dict[str, Any]:
    """The sum of streams' (or processes') stats: numbers added, counters merged."""
    total: dict[str, Any] = {}
    for s in stats:
        for key, value in s.items():
            if isinstance(value, dict):
                total.setdefault(key, Counter()).update(value)
            else:
                total[key] = total.get(key, 0) + value
    return {k: dict(v) if isinstance(v, Counter) else v for k, v in total.items()}


# -- the learner --------------------------------------------------------------
def learner_core(run_dir: Path, streams: int, round_steps: int):
    from learner.algo.factory import make_algorithm
    from learner.contract.config import TrainConfig
    from learner.contract.problem import build_problem
    from learner.service.core import LearnerCore
    from learner.service.rundir import RunDir

    cfg = TrainConfig.from_dict(
        {
            "env": TOY,
            "scenes": streams,
            "steps": 10**12,
            "steps_per_round": round_steps,
            "eval_episodes": 0,
            "checkpoint_every": 10**9,
            "ppo": {"hidden": 16, "minibatch_size": 256, "epochs": 2},
            "runtime": {"max_episode_bytes": MAX_EPISODE_BYTES},
        }
    )
    problem = build_problem(cfg)
    algo = make_algorithm(cfg, problem.specs, problem.mapping)
    return LearnerCore(cfg, algo, problem, RunDir(run_dir, tensorboard=False))


def recorded_episodes(core, n: int) -> list[bytes]:
    import envs
    from learner.contract.runner import SceneRunner
    from learner.contract.wire import encode_episode

    runner = SceneRunner(envs.make(TOY), core.problem.mapping, 0, seed=0, worker_id="load")
    runner.set_weights(core.algo.actor_weights(), core.algo.version)
    return [  # packed, as scene workers send them
        encode_episode(runner.run_episode(), packed=True).SerializeToString() for _ in range(n)
    ]


def run(
    streams: int = 32,
    seconds: float = 30.0,
    invalid: float = 0.1,
    procs: int = 2,
    round_steps: int = 1024,
    every: float = 0.5,
    seed: int = 0,
    run_dir: Path | None = None,
    credits: bool = True,
) -> dict[str, Any]:
    """The whole measurement; returns the numbers ``table`` prints and ``main`` writes."""
    from learner.contract.client import AUTH_HEADER
    from learner.service.server import serve

    with tempfile.TemporaryDirectory() as tmp:
        core = learner_core(Path(run_dir or tmp) / "run", streams, round_steps)
        server, port = serve(
            core, TOKEN, "127.0.0.1", 0, MAX_EPISODE_BYTES, max_workers=2 * streams + 16
        )
        templates = recorded_episodes(core, 64)
        setup = {
            "address": f"127.0.0.1:{port}",
            "metadata": ((AUTH_HEADER, f"Bearer {TOKEN}"),),
            "wrong_metadata": ((AUTH_HEADER, "Bearer not-the-token"),),
            "templates": templates,
            "invalid": invalid_messages(templates[0]),
            "fraction": invalid,
            "seconds": seconds,
            "seed": seed,
            "credits": credits,
        }
        ctx = mp.get_context("spawn")  # no fork of a process with gRPC threads
        ready, go, results = ctx.Semaphore(0), ctx.Event(), ctx.Queue()
        procs = max(1, min(procs, streams))
        workers = [
            ctx.Process(
                target=pusher,
                args=(list(range(p, streams, procs)), setup, ready, go, results),
                daemon=True,
            )
            for p in range(procs)
        ]
        stop = threading.Event()
        trainer = threading.Thread(target=core.train_forever, args=(stop,), daemon=True)
        samples: list[dict[str, Any]] = []
        try:
            for w in workers:
                w.start()
            for _ in workers:
                if not ready.acquire(timeout=120):
                    raise RuntimeError("a pusher process did not start")
            trainer.start()
            t0 = time.monotonic()
            go.set()
            parts = []
            while len(parts) < len(workers):
                samples.append(_sample(core, t0))
                try:
                    parts.append(results.get(timeout=every))
                except queue.Empty:
                    if time.monotonic() - t0 > seconds + 120:
                        raise RuntimeError("the pushers did not finish") from None
            elapsed = time.monotonic() - t0
            samples.append(_sample(core, t0))
            for w in workers:
                w.join(timeout=30)
        finally:
            stop.set()
            if trainer.ident is not None:
                trainer.join(timeout=30)
            core.stop()
            server.stop(grace=0)
            for w in workers:
                if w.is_alive():
                    w.terminate()
        status = core.status()
    settings = {
        "streams": streams,
        "procs": procs,
        "seconds": seconds,
        "invalid": invalid,
        "round_steps": round_steps,
        "buffer_rounds": core.cfg.runtime.buffer_rounds,
        "max_episode_bytes": MAX_EPISODE_BYTES,
        "learner": "trains (PPO, hidden 16), not ingest_only",
        "credits": credits,
        "seed": seed,
        "cpus": os.cpu_count(),
        "load_average_at_end": os.getloadavg(),
    }
    return _result(status, _merge(parts), samples, elapsed, settings)


def _sample(core, t0: float) -> dict[str, Any]:
    s = core.status()
    return {
        "seconds": time.monotonic() - t0,
        "rss_mib": rss_mib(),
        "buffer_steps": s["buffer_steps"],
        "received": s["episodes_received"],
        "version": s["version"],
    }


def _result(status, streams, samples, elapsed, settings) -> dict[str, Any]:
    half = elapsed / 2
    first = [x["rss_mib"] for x in samples if x["seconds"] < half] or [samples[0]["rss_mib"]]
    second = [x["rss_mib"] for x in samples if x["seconds"] >= half] or [samples[-1]["rss_mib"]]
    accepted = status["episodes_trained"] + status["episodes_buffered"]
    keys = (
        "version",
        "env_steps",
        "trained_env_steps",
        "episodes_received",
        "episodes_trained",
        "episodes_stale",
        "episodes_rejected",
        "episodes_duplicate",
        "episodes_overflow",
        "episodes_buffered",
        "rejected_by_reason",
        "buffer_peak_steps",
        "buffer_limit_steps",
        "env_steps_stale",
        "env_steps_overflow",
        "credits",
    )
    wasted = status["env_steps_stale"] + status["env_steps_overflow"]
    return {
        "settings": settings,
        "seconds": elapsed,
        "learner": {k: status[k] for k in keys},
        "streams": streams,
        "waste": {
            "valid_env_steps_sent": streams["valid_steps_sent"],
            "stale_env_steps": status["env_steps_stale"],
            "overflow_env_steps": status["env_steps_overflow"],
            "wasted_fraction": wasted / max(streams["valid_steps_sent"], 1),
        },
        "rates": {
            "accepted_per_s": accepted / elapsed,
            "env_steps_per_s": status["env_steps"] / elapsed,
            "updates_per_s": status["version"] / elapsed,
            "rejected_per_s": {r: n / elapsed for r, n in status["rejected_by_reason"].items()},
        },
        "rss_mib": {
            "start": samples[0]["rss_mib"],
            "peak": max(x["rss_mib"] for x in samples),
            "end": samples[-1]["rss_mib"],
            "first_half_peak": max(first),
            "second_half_peak": max(second),
        },
        "buffer_steps_sampled_max": max(x["buffer_steps"] for x in samples),
        "samples": samples,
    }


def table(r: dict[str, Any]) -> str:
    L, S, R, M = r["learner"], r["streams"], r["rates"], r["rss_mib"]
    st = r["settings"]
    invalid = sum(S["invalid_sent"].values())
    lines = [
        f"{st['streams']} streams in {st['procs']} processes, {r['seconds']:.1f} s, "
        f"{100 * st['invalid']:.0f} % invalid, learner training (rounds of "
        f"{st['round_steps']} steps), credits {'on' if st['credits'] else 'off'}",
        f"load average {st['load_average_at_end'][0]:.1f} on {st['cpus']} CPUs at the end",
        "",
        f"{'what':<40}{'value':>14}",
        f"{'episodes/s accepted (trained or buffered)':<40}{R['accepted_per_s']:>14,.0f}",
        f"{'env steps/s accepted':<40}{R['env_steps_per_s']:>14,.0f}",
        f"{'updates (versions), per s':<40}{L['version']:>8} {R['updates_per_s']:>5.1f}",
        f"{'sent: valid / invalid':<40}{S['valid_sent']:>8,} / {invalid:,}",
        f"{'rejects/s, all reasons':<40}{L['episodes_rejected'] / r['seconds']:>14,.1f}",
    ]
    for reason in sorted(L["rejected_by_reason"]):
        n = L["rejected_by_reason"][reason]
        lines.append(f"{'  ' + reason:<40}{R['rejected_per_s'][reason]:>14,.1f}  ({n:,})")
    W, C = r["waste"], L["credits"]
    lines += [
        f"{'backpressure: buffer_full pauses':<40}{S['pauses']:>14,}",
        f"{'  seconds paused, all streams':<40}{S['paused_seconds']:>14,.1f}",
        f"{'credits: waits / seconds, all streams':<40}"
        f"{S['credit_waits']:>8,} / {S['credit_wait_seconds']:,.1f}",
        f"{'  episodes promised / unpromised':<40}"
        f"{C['episodes_promised']:>8,} / {C['episodes_unpromised']:,}",
        f"{'overflow (refused, buffer full)':<40}{L['episodes_overflow']:>14,}",
        f"{'stale / duplicate':<40}{L['episodes_stale']:>8,} / {L['episodes_duplicate']:,}",
        f"{'env steps thrown away: stale + overflow':<40}"
        f"{W['stale_env_steps']:>8,} + {W['overflow_env_steps']:,}",
        f"{'  of valid env steps sent':<40}{100 * W['wasted_fraction']:>13.1f}%"
        f"  (of {W['valid_env_steps_sent']:,})",
        f"{'buffer peak / bound (env steps)':<40}"
        f"{L['buffer_peak_steps']:>8,} / {L['buffer_limit_steps']:,}"
        f" (+{MAX_EPISODE_STEPS - 1} for the last episode)",
        f"{'RSS start / peak / end (MiB)':<40}"
        f"{M['start']:>8.1f} / {M['peak']:.1f} / {M['end']:.1f}",
        f"{'RSS peak, 1st half / 2nd half (MiB)':<40}"
        f"{M['first_half_peak']:>8.1f} / {M['second_half_peak']:.1f}",
        f"{'stream errors':<40}{sum(S['errors'].values()):>14}  {S['errors'] or ''}",
    ]
    return "\n".join(lines)


def compare(off: dict[str, Any], on: dict[str, Any]) -> str:
    """Before (credits off) and after (on), side by side."""
    rows = [
        ("valid env steps sent", lambda r: f"{r['waste']['valid_env_steps_sent']:,}"),
        ("env steps accepted", lambda r: f"{r['learner']['env_steps']:,}"),
        ("episodes trained", lambda r: f"{r['learner']['episodes_trained']:,}"),
        ("updates", lambda r: f"{r['learner']['version']:,}"),
        ("overflow episodes", lambda r: f"{r['learner']['episodes_overflow']:,}"),
        ("stale episodes", lambda r: f"{r['learner']['episodes_stale']:,}"),
        ("env steps thrown away", lambda r: f"{100 * r['waste']['wasted_fraction']:.1f} %"),
        ("buffer peak (env steps)", lambda r: f"{r['learner']['buffer_peak_steps']:,}"),
    ]
    lines = [f"{'':<28}{'credits off':>14}{'credits on':>14}"]
    lines += [f"{name:<28}{f(off):>14}{f(on):>14}" for name, f in rows]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--streams", type=int, default=32)
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--invalid", type=float, default=0.1, help="fraction of messages")
    parser.add_argument("--procs", type=int, default=2, help="pusher processes")
    parser.add_argument("--round", type=int, default=1024, help="env steps per round")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--credits", choices=("on", "off", "both"), default="both", help="flow control"
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    modes = {"on": (True,), "off": (False,), "both": (False, True)}[args.credits]
    results = {}
    for credits in modes:
        r = run(
            args.streams,
            args.seconds,
            args.invalid,
            args.procs,
            args.round,
            seed=args.seed,
            credits=credits,
        )
        print(table(r), end="\n\n")
        results[f"credits_{'on' if credits else 'off'}"] = r
    if len(results) == 2:
        print(compare(results["credits_off"], results["credits_on"]))
    out = results if len(results) == 2 else next(iter(results.values()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
