"""A light load client of the learner's door: one process, grpc and the protos only (no
torch, no numpy), replaying recorded episodes as fast as the learner takes them.

Started by ``benchmarks/throughput.py`` (``--ingest-procs``) and
``benchmarks/ingest_saturation.py``, one process per group of streams:

    python benchmarks/ingest_client.py --address 127.0.0.1:PORT --token T \\
        --templates FILE --streams 3,4 --episodes 500 --batch 16

``FILE`` holds the recorded episodes: a JSON header line ``{"steps": [...]}`` (env steps of
each template), then each template's serialised ``Episode`` as a 4-byte little-endian
length and the bytes. Each stream ``s`` sends ``--episodes`` episodes, the templates in turn,
as worker ``bench-s`` (its incarnation too) with episode indices 0, 1, ..., on its own
channel: ``PushEpisodes`` with one episode per message (``--batch 1``), or with ``--batch``
episodes per message ``PushEpisodeBatches`` (``--form episodes``) or ``PushEpisodeBlocks``
(``--form blocks``: column by column, from packed templates). Every message is serialised
before the clock starts. The process prints ``ready``, waits for a line on stdin, pushes,
and prints one JSON line: its start and end (``time.perf_counter``, the machine's monotonic
clock, comparable between processes), and the learner's replies summed.
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import grpc

from protos import mpo_pb2 as pb

PUSH = "/mpo.v1.Learner/PushEpisodes"
PUSH_BATCHES = "/mpo.v1.Learner/PushEpisodeBatches"
PUSH_BLOCKS = "/mpo.v1.Learner/PushEpisodeBlocks"
FORMS = ("episodes", "blocks")  # messages of --batch episodes: EpisodeBatch or EpisodeBlock
WEIGHTS = "/mpo.v1.Learner/StreamWeights"


def read_templates(path: Path) -> tuple[list[bytes], list[int]]:
    """The templates' serialised episodes and their env steps (``write_templates``' file)."""
    raw = path.read_bytes()
    head, _, body = raw.partition(b"\n")
    steps = json.loads(head)["steps"]
    episodes, at = [], 0
    while at < len(body):
        (n,) = struct.unpack_from("<I", body, at)
        episodes.append(body[at + 4 : at + 4 + n])
        at += 4 + n
    if len(episodes) != len(steps):
        raise ValueError(f"{path}: {len(episodes)} episodes, {len(steps)} step counts")
    return episodes, steps


def write_templates(path: Path, episodes: list[bytes], steps: list[int]) -> None:
    """Write ``read_templates``' file."""
    with path.open("wb") as f:
        f.write(json.dumps({"steps": steps}).encode() + b"\n")
        for data in episodes:
            f.write(struct.pack("<I", len(data)) + data)


def stream_messages(
    templates: list[bytes],
    steps: list[int],
    stream: int,
    episodes: int,
    batch: int,
    form: str = "episodes",
) -> tuple[list[bytes], int, int]:
    """Stream ``stream``'s messages, serialised: ``episodes`` episodes in messages of
    ``batch`` (``form``: an ``EpisodeBatch`` of ``Episode`` bytes, or an ``EpisodeBlock``,
    which needs packed templates); also their env steps and bytes."""
    worker = f"bench-{stream}"
    out: list[bytes] = []
    pending: list[pb.Episode] = []
    total_steps = total_bytes = 0

    def flush() -> None:
        if form == "blocks":
            out.append(block_message(pending, worker))
        else:
            out.append(
                pb.EpisodeBatch(
                    episodes=[m.SerializeToString() for m in pending]
                ).SerializeToString()
            )
        pending.clear()

    for i in range(episodes):
        k = (stream + i) % len(templates)
        msg = pb.Episode.FromString(templates[k])
        msg.worker_id = worker
        msg.incarnation = worker
        msg.episode_index = i
        total_steps += steps[k]
        if batch == 1:
            out.append(msg.SerializeToString())
            total_bytes += len(out[-1])
            continue
        pending.append(msg)
        if len(pending) == batch:
            flush()
            total_bytes += len(out[-1])
    if pending:
        flush()
        total_bytes += len(out[-1])
    return out, total_steps, total_bytes


def block_message(episodes: list[pb.Episode], worker: str) -> bytes:
    """The serialised ``EpisodeBlock`` of ``episodes`` (packed ``Episode`` messages of one
    worker, with the same agents): each ``Columns`` buffer cut into its eight columns and
    the columns of all the episodes joined, in plain Python."""
    block = pb.EpisodeBlock(worker_id=worker, incarnation=episodes[0].incarnation)
    block.scene_id.extend(m.scene_id for m in episodes)
    block.episode_index.extend(m.episode_index for m in episodes)
    for j, first in enumerate(episodes[0].trajectories):
        a = block.agents.add(agent=first.agent)
        c = first.columns
        a.obs_dim, a.action_dim, a.logp_dim = c.obs_dim, c.action_dim, c.logp_dim
        parts: list[list[bytes]] = [[] for _ in range(8)]
        for m in episodes:
            t = m.trajectories[j]
            if t.agent != first.agent or not t.HasField("columns"):
                raise ValueError("block_message: packed episodes with the same agents only")
            c = t.columns
            T, D, A, K = c.steps, c.obs_dim, c.action_dim, c.logp_dim
            a.policy_id.append(t.policy_id)
            a.version.append(t.version)
            a.outcome.append(t.outcome)
            a.steps.append(T)
            sizes = (8 * T if A == 0 else 4 * T * A, 4 * T * D, 4 * D, 4 * T * K, 4 * T, T, T, T)
            at = 0
            for part, size in zip(parts, sizes, strict=True):
                part.append(c.data[at : at + size])
                at += size
        a.data = b"".join(b"".join(part) for part in parts)
    return block.SerializeToString()


def run_clients(
    address: str,
    token: str,
    templates: Path,
    streams: int,
    procs: int,
    episodes: int,
    batch: int,
    timeout: float = 600.0,
    publish: Callable[[], int] | None = None,
    versions: int = 0,
    gap: float = 0.25,
    form: str = "episodes",
) -> dict:
    """``streams`` streams of ``episodes`` episodes each, spread round-robin over ``procs``
    client processes of this script, all started together once every one is ready: the
    env steps/s, episodes/s and MB/s the learner took, from the go signal to the last
    stream's end, and the replies summed. With ``publish`` (it publishes a new weights
    version and returns its number) and ``versions`` > 0, then a weights stream per stream:
    ``versions`` versions published ``gap`` seconds apart, and ``broadcast``: per version
    the seconds from its publish until every stream had it."""
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH", "")) if p)
    groups = [g for g in (list(range(streams))[i::procs] for i in range(procs)) if g]
    children = []
    try:
        for group in groups:
            cmd = [
                sys.executable, __file__, "--address", address, "--token", token,
                "--templates", str(templates), "--streams", ",".join(map(str, group)),
                "--episodes", str(episodes), "--batch", str(batch),
                "--weights", str(versions if publish is not None else 0), "--form", form,
            ]  # fmt: skip
            children.append(
                subprocess.Popen(
                    cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env
                )
            )
        for child in children:
            line = child.stdout.readline().strip()
            if line != "ready":
                raise RuntimeError(f"ingest client {child.pid} said {line!r}, not ready")
        start = time.perf_counter()
        for child in children:
            child.stdin.write("go\n")
            child.stdin.flush()
        results = [json.loads(child.stdout.readline()) for child in children]
        broadcast = None
        if publish is not None and versions > 0:
            broadcast = _broadcast(children, publish, versions, gap)
        for child in children:
            child.wait(timeout)
    finally:
        for child in children:
            if child.poll() is None:
                child.kill()
                child.wait()
    seconds = max(r["end"] for r in results) - start
    total = {k: sum(r[k] for r in results) for k in ("env_steps", "bytes", "messages")}
    replies = {k: sum(r[k] for r in results) for k in ("accepted", "stale", "overflow")}
    n = streams * episodes
    return {
        "streams": streams,
        "procs": len(children),
        "batch": batch,
        "form": form,
        "episodes": n,
        **total,
        **replies,
        "errors": [e for r in results for e in r["errors"]],
        "seconds": seconds,
        "env_steps_per_s": total["env_steps"] / seconds,
        "episodes_per_s": n / seconds,
        "mb_per_s": total["bytes"] / 1e6 / seconds,
        "broadcast": broadcast,
    }


def _broadcast(children, publish: Callable[[], int], versions: int, gap: float) -> dict:
    """Publish ``versions`` versions once every child's streams hold the current one; per
    version the seconds until the last stream of all had it."""
    for child in children:
        line = child.stdout.readline().strip()
        if line != "subscribed":
            raise RuntimeError(f"ingest client {child.pid} said {line!r}, not subscribed")
    published: dict[str, float] = {}
    for _ in range(versions):
        start = time.perf_counter()
        published[str(publish())] = start
        time.sleep(gap)
    seen = [json.loads(child.stdout.readline()) for child in children]
    streams = sum(r["streams"] for r in seen)
    to_all, missing = [], 0
    for version, start in published.items():
        times = [t for r in seen for t in r["arrivals"].get(version, [])]
        if len(times) < streams:  # some stream skipped it (or never got it)
            missing += 1
            continue
        to_all.append(max(times) - start)
    return {
        "versions": versions,
        "gap_seconds": gap,
        "to_all_seconds": to_all,
        "median_to_all_ms": 1e3 * sorted(to_all)[len(to_all) // 2] if to_all else None,
        "max_to_all_ms": 1e3 * max(to_all) if to_all else None,
        "versions_missing": missing,  # not seen by every stream
        "errors": [e for r in seen for e in r["errors"]],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--address", required=True)
    parser.add_argument("--token", required=True)
    parser.add_argument("--templates", type=Path, required=True)
    parser.add_argument("--streams", required=True, help="stream numbers, comma-separated")
    parser.add_argument("--episodes", type=int, required=True, help="per stream")
    parser.add_argument("--batch", type=int, default=1, help="episodes per message")
    parser.add_argument(
        "--weights", type=int, default=0, help="then watch this many new weights versions"
    )
    parser.add_argument(
        "--form",
        choices=FORMS,
        default="episodes",
        help="--batch > 1: EpisodeBatch or EpisodeBlock",
    )
    args = parser.parse_args(argv)
    if args.batch < 1 or args.episodes < 1:
        parser.error("--batch and --episodes must be >= 1")
    templates, steps = read_templates(args.templates)
    streams = [int(s) for s in args.streams.split(",")]
    method = PUSH if args.batch == 1 else PUSH_BLOCKS if args.form == "blocks" else PUSH_BATCHES
    meta = (("authorization", f"Bearer {args.token}"),)
    options = [("grpc.max_send_message_length", 256 << 20)]
    plans = []
    for s in streams:
        messages, n_steps, n_bytes = stream_messages(
            templates, steps, s, args.episodes, args.batch, args.form
        )
        channel = grpc.insecure_channel(args.address, options=options)
        grpc.channel_ready_future(channel).result(timeout=60)
        call = channel.stream_unary(method, lambda b: b, pb.PushSummary.FromString)
        plans.append((channel, call, messages, n_steps, n_bytes))
    replies: list[pb.PushSummary | str] = [""] * len(plans)

    def push(i: int) -> None:
        _, call, messages, _, _ = plans[i]
        try:
            replies[i] = call(iter(messages), metadata=meta)
        except grpc.RpcError as err:
            replies[i] = f"{err.code().name}: {err.details()}"

    print("ready", flush=True)
    sys.stdin.readline()
    start = time.perf_counter()
    threads = [threading.Thread(target=push, args=(i,)) for i in range(len(plans))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    end = time.perf_counter()
    errors = [r for r in replies if isinstance(r, str)]
    ok = [r for r in replies if not isinstance(r, str)]
    print(
        json.dumps(
            {
                "start": start,
                "end": end,
                "streams": len(plans),
                "env_steps": sum(p[3] for p in plans),
                "bytes": sum(p[4] for p in plans),
                "messages": sum(len(p[2]) for p in plans),
                "accepted": sum(r.accepted for r in ok),
                "stale": sum(r.stale for r in ok),
                "overflow": sum(r.overflow for r in ok),
                "errors": errors,
            }
        ),
        flush=True,
    )
    if args.weights > 0:
        print(json.dumps(watch_weights(plans, streams, meta, args.weights)), flush=True)
    for channel, *_ in plans:
        channel.close()
    return 0


def watch_weights(plans, streams: list[int], meta, versions: int) -> dict:
    """Open a weights stream per stream (no credits), print ``subscribed`` once each has
    the current version, then note when each of the next ``versions`` versions arrives:
    ``{"arrivals": {version: [perf_counter per stream]}}``."""
    arrivals: dict[int, list[float]] = {}
    lock = threading.Lock()
    subscribed = threading.Semaphore(0)
    failures: list[str] = []

    def watch(i: int) -> None:
        channel = plans[i][0]
        call = channel.unary_stream(WEIGHTS, pb.WeightsRequest.SerializeToString, lambda b: b)
        request = pb.WeightsRequest(worker_id=f"bench-{streams[i]}", have_version=-1)
        it = call(request, metadata=meta)
        try:
            last = pb.Weights.FromString(next(it)).version
            subscribed.release()
            target = last + versions
            for data in it:
                now = time.perf_counter()
                version = pb.Weights.FromString(data).version
                if version > last:
                    with lock:
                        arrivals.setdefault(version, []).append(now)
                    last = version
                if last >= target:
                    break
        except grpc.RpcError as err:
            failures.append(f"{err.code().name}: {err.details()}")
            subscribed.release()
        finally:
            it.cancel()

    threads = [threading.Thread(target=watch, args=(i,)) for i in range(len(plans))]
    for t in threads:
        t.start()
    for _ in threads:
        subscribed.acquire()
    print("subscribed", flush=True)
    for t in threads:
        t.join()
    return {
        "streams": len(plans),
        "arrivals": {str(v): ts for v, ts in arrivals.items()},
        "errors": failures,
    }


if __name__ == "__main__":
    raise SystemExit(main())
