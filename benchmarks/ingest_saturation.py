"""Where one learner saturates: ingest and weights broadcast against the number of light
client processes, beside the update's rate; the figure of docs/scaling.md.

    python benchmarks/ingest_saturation.py                        # 1 ... 256 clients
    python benchmarks/ingest_saturation.py --clients 1 4 --episodes 400 --out /tmp/s.json

For each number N of ``--clients``, each ``--batch`` size and, for a batch over 1, each of
``--forms`` (``EpisodeBatch`` of packed episodes, ``EpisodeBlock``): an ``ingest_only`` learner
served from this process (``throughput.ingest_server``) and N client processes of
``benchmarks/ingest_client.py`` (grpc and the protos only, one stream each, replaying
recorded USV episodes, every message serialised before the clock starts) pushing
``--episodes`` episodes in all, as fast as the learner takes them: the env steps/s the
learner accepted (its buffer sized to hold them all: the clients ask for no credits).
Then, at the first batch size, the weights fan-out: each client holds a weights stream and
``--versions`` versions are published 0.25 s apart: the time until every stream had each.
Once, the learner's update: ``throughput.measure_update`` on one recorded round (one torch
thread, the stacked update), as env steps/s trained; and one scene worker's tight loop
(``throughput.measure_tight``), so that N scene workers would make N times that.

Everything runs on this machine: the clients share its cores with the learner, so past the
core count the ingest figure is the machine's, not the learner's alone. Prints a table,
writes JSON (``--out``) and the figure (``--figure``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

# the two scripts beside this one: Python puts a script's own folder first on the path
import ingest_client
import throughput

HERE = Path(__file__).resolve().parent

DEFAULT_OUT = HERE / "results" / "ingest_saturation.json"
DEFAULT_FIGURE = HERE.parent / "docs" / "scaling_saturation.png"


def series(batches: list[int], forms) -> list[tuple[int, str]]:
    """The (batch, form) pairs a sweep measures: each batch as episodes, each batch over 1
    also in the other forms."""
    return [
        (b, f)
        for f in ingest_client.FORMS
        if f in forms
        for b in batches
        if b > 1 or f == "episodes"
    ]


def sweep(
    clients: list[int],
    batches: list[int],
    episodes: int,
    versions: int,
    seed: int,
    forms: tuple[str, ...] = ingest_client.FORMS,
):
    rows = []
    for n in clients:
        for i, (batch, form) in enumerate(series(batches, forms)):
            calls = 2 * n + 16  # a push and a weights stream per client, and room
            # a buffer that holds every episode (no credits asked: a full one would refuse)
            rounds = 2.0 * episodes * 200 / throughput.TrainConfig().steps_per_round + 2.0
            server = throughput.ingest_server(32, seed, calls, rounds)
            with server as (address, path, core, publish):
                per_stream = max(1, episodes // n)
                print(
                    f"[{time.strftime('%H:%M:%S')}] {n} clients, batch {batch}, {form} ...",
                    flush=True,
                )
                r = ingest_client.run_clients(
                    address, throughput.TOKEN, path, n, n, per_stream, batch,
                    publish=publish if i == 0 else None, versions=versions, form=form,
                )  # fmt: skip
                status = core.status()
                r["learner_received"] = status["episodes_received"]
                r["accepted_env_steps_per_s"] = status["env_steps"] / r["seconds"]
            rows.append(r)
    return rows


def plot(rows, update_rate: float, worker_rate: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 5.2))
    for batch, form in sorted({(r["batch"], r.get("form", "episodes")) for r in rows}):
        pts = [r for r in rows if (r["batch"], r.get("form", "episodes")) == (batch, form)]
        label = f"ingest, {batch} episode{'s' if batch > 1 else ''} per message"
        if form == "blocks":
            label += " as blocks"
        left.plot(
            [r["procs"] for r in pts],
            [r["accepted_env_steps_per_s"] for r in pts],
            "o-",
            label=label,
        )
    ns = sorted({r["procs"] for r in rows})
    left.plot(ns, [n * worker_rate for n in ns], "k:", label="N scene workers would make")
    left.axhline(update_rate, color="tab:red", ls="--", label="the learner's update trains")
    left.axhline(1e6, color="grey", ls="-.", lw=0.8, label="1M env steps/s")
    left.set(xscale="log", yscale="log", xlabel="client processes N", ylabel="env steps/s")
    left.set_title("ingest into one learner (this 2-core machine)")
    left.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    left.grid(alpha=0.3, which="both")
    fan = [r for r in rows if r.get("broadcast") and r["broadcast"]["median_to_all_ms"]]
    right.plot(
        [r["procs"] for r in fan], [r["broadcast"]["median_to_all_ms"] for r in fan], "o-",
        label="median",
    )  # fmt: skip
    right.plot(
        [r["procs"] for r in fan], [r["broadcast"]["max_to_all_ms"] for r in fan], "x--",
        label="max",
    )  # fmt: skip
    top = max((r["broadcast"]["max_to_all_ms"] for r in fan), default=1.0)
    right.set(xscale="log", xlabel="weights streams N", ylabel="ms", ylim=(0, 1.25 * top))
    for ax in (left, right):
        ax.set_xticks(ns, [str(n) for n in ns])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    right.set_title("a weights version: publish -> every stream has it")
    right.legend(fontsize=8)
    right.grid(alpha=0.3, which="both")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clients", type=int, nargs="+", default=[1, 4, 16, 64, 256])
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 32])
    parser.add_argument(
        "--forms", nargs="+", choices=ingest_client.FORMS, default=list(ingest_client.FORMS)
    )
    parser.add_argument("--episodes", type=int, default=8000, help="pushed per point, in all")
    parser.add_argument("--versions", type=int, default=5, help="weights fan-out, per point")
    parser.add_argument("--update-repeats", type=int, default=2)
    parser.add_argument("--tight-seconds", type=float, default=5.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--figure", type=Path, default=DEFAULT_FIGURE)
    args = parser.parse_args(argv)
    if min(args.clients) < 1 or min(args.batch) < 1 or args.episodes < 1:
        parser.error("--clients, --batch and --episodes must be >= 1")
    started = time.perf_counter()
    round_steps = throughput.TrainConfig().steps_per_round
    update = throughput.measure_update(round_steps, args.update_repeats, args.seed)
    update_rate = update["round_env_steps"] / update["full_fast_update_seconds"]
    tight = throughput.measure_tight(args.tight_seconds, args.seed)
    worker_rate = tight["steps_per_s"]
    rows = sweep(args.clients, args.batch, args.episodes, args.versions, args.seed, args.forms)
    print(f"\n{'clients':>8} {'batch':>6} {'form':>9} {'env steps/s':>12} {'episodes/s':>11}"
          f" {'MB/s':>7} {'to all (ms)':>12}")  # fmt: skip
    for r in rows:
        b = r.get("broadcast") or {}
        fan = b.get("median_to_all_ms")
        print(
            f"{r['procs']:>8} {r['batch']:>6} {r['form']:>9} "
            f"{r['accepted_env_steps_per_s']:>12,.0f} "
            f"{r['episodes_per_s']:>11,.0f} {r['mb_per_s']:>7.1f} "
            f"{'-' if fan is None else f'{fan:.1f}':>12}"
        )
    print(f"update: {update_rate:,.0f} env steps/s trained; one scene worker: {worker_rate:,.0f}")
    result = {
        "command": " ".join(["benchmarks/ingest_saturation.py", *(argv or sys.argv[1:])]),
        "cpu_count": os.cpu_count(),
        "update_env_steps_per_s": update_rate,
        "update": {k: v for k, v in update.items() if not isinstance(v, (list, dict))},
        "scene_worker_env_steps_per_s": worker_rate,
        "points": rows,
        "wall_seconds": time.perf_counter() - started,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    plot(rows, update_rate, worker_rate, args.figure)
    print(f"wrote {args.out} and {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
