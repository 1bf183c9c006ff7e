"""Does the learner's memory stay flat? Runs the default distributed job (USV, MPO, one
scene worker per CPU) for ``--minutes`` and samples the learner actor's resident memory.

    python benchmarks/memory_soak.py                 # 30 minutes
    python benchmarks/memory_soak.py --minutes 2 --out /tmp/soak.json

Prints the samples and the start/end figures, and writes JSON. The first sample is taken
once training has started (after the first update), so that it includes the networks,
the optimisers and one round in the buffer.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import ray

from learner.app.job import Job
from learner.contract.config import TrainConfig
from learner.service.ray_init import init_ray

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "memory_soak.json"


def rss_mib(pid: int) -> float:
    """Resident memory of a process on this machine, from /proc (Linux)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for pid {pid}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--every", type=float, default=30.0, help="seconds between samples")
    parser.add_argument("--scenes", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--run", type=Path, default=Path("runs/bench-memory-soak"))
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()

    cfg = TrainConfig.from_dict({"scenes": args.scenes, "steps": 10**12, "eval_episodes": 0})
    started = init_ray(None)
    job = Job(cfg, args.run, resume=False)
    samples = []
    try:
        pid = ray.get(job.learner.pid.remote())
        while job.status()["version"] < 1:
            time.sleep(1)
        t0 = time.monotonic()
        while True:
            s = job.status()
            rss = rss_mib(pid)
            elapsed = time.monotonic() - t0
            samples.append(
                {
                    "seconds": elapsed,
                    "rss_mib": rss,
                    "version": s["version"],
                    "env_steps": s["env_steps"],
                    "buffered": s["episodes_buffered"],
                }
            )
            print(
                f"{elapsed / 60:6.1f} min  learner RSS {rss:8.1f} MiB  version {s['version']:5d}"
                f"  env steps {s['env_steps']:>11,}  buffered {s['episodes_buffered']}",
                flush=True,
            )
            if elapsed >= args.minutes * 60:
                break
            time.sleep(args.every)
    finally:
        job.shutdown()
        if started:
            ray.shutdown()
    first, last = samples[0], samples[-1]
    peak = max(x["rss_mib"] for x in samples)
    print(
        f"\nlearner RSS: start {first['rss_mib']:.1f} MiB, end {last['rss_mib']:.1f} MiB, "
        f"peak {peak:.1f} MiB, over {last['seconds'] / 60:.1f} min and "
        f"{last['version'] - first['version']} updates"
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "config": cfg.to_dict(),
                "samples": samples,
                "start_mib": first["rss_mib"],
                "end_mib": last["rss_mib"],
                "peak_mib": peak,
            },
            indent=1,
        )
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
