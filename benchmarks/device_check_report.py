"""The report of ``benchmarks/device_check.sh``: one JSON and one PNG from what its stages
left in the work folder; also its torch probe.

    python benchmarks/device_check_report.py torch FILE      # which torch, CUDA or not
    python benchmarks/device_check_report.py report --work WORK --out OUT

``torch`` writes to ``FILE`` (JSON) and prints: torch's version, its CUDA build (none for a
CPU build), whether it sees a CUDA device (its name and memory) and what ``nvidia-smi -L``
lists. ``report`` reads, under ``WORK``: ``stages.tsv`` (one line per stage: name,
status, exit code, seconds, limit, note), ``torch.json``, ``update_<device>.json``
(``benchmarks/throughput.py --only update``), ``settings.json`` and the run directories
``runs/<name>`` of ``mpo train`` (``summary.json``, ``metrics.jsonl``): ``M<m>`` for the
sweep, ``M<m>-cpu`` for the baseline with the learner on cpu. Writes
``OUT/device_check.json`` and ``OUT/success_vs_wallclock.png``: each learned agent's success
rate and return against the scripted players over wall-clock, one line per M (the
evaluations during training, at the time the weights they played were made; the untrained
evaluation at 0 s and the final one at the end of training). Nothing is asserted; a
missing piece is reported as missing.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

UPDATE_KEYS = (
    "learner_samples_per_s",
    "bare_samples_per_s",
    "full_update_seconds",
    "round_env_steps",
    "samples_per_pass",
    "torch_threads",
    "device",
    "device_name",
)


def read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def read_stages(path: Path) -> list[dict[str, Any]]:
    stages = []
    if not path.exists():
        return stages
    for line in path.read_text().splitlines():
        parts = line.split("\t")
        if len(parts) < 6:
            continue
        name, status, rc, seconds, limit, note = parts[:6]
        stages.append(
            {
                "name": name,
                "status": status,
                "rc": int(rc) if rc.lstrip("-").isdigit() else None,
                "seconds": float(seconds) if seconds else None,
                "limit_s": float(limit) if limit else None,
                "note": note,
            }
        )
    return stages


def update_result(path: Path) -> dict[str, Any] | None:
    """The ``update`` measurement of a throughput.py report, the numbers that matter."""
    report = read_json(path)
    if not report:
        return None
    up = report.get("results", {}).get("update", {})
    if "error" in up:
        return {"error": up["error"]}
    return {k: up.get(k) for k in UPDATE_KEYS}


def _metrics(run: Path) -> list[dict[str, Any]]:
    path = run / "metrics.jsonl"
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except ValueError:
            continue  # a line cut short by a kill
    return rows


def eval_curve(rows: list[dict[str, Any]], summary: dict[str, Any] | None) -> list[dict]:
    """Points ``{t, version, env_steps, <agent>: {success_rate, return}}``: the untrained
    evaluation at t = 0, each evaluation during training at the time its weights version
    was made, and the final evaluation at the end of training."""
    made = {r["updates"]: r for r in rows if "updates" in r and "time" in r}
    points = []
    summary = summary or {}

    def point(t, version, steps, results) -> dict[str, Any]:
        return {"t": t, "version": version, "env_steps": steps, **results}

    untrained = summary.get("untrained") or {}
    if untrained:
        points.append(
            point(
                0.0,
                0,
                0,
                {
                    a: {"success_rate": r["success_rate"], "return": r["return_mean"]}
                    for a, r in untrained.items()
                },
            )
        )
    for r in rows:
        agents = sorted(
            k.split("/")[1] for k in r if k.startswith("eval/") and k.endswith("/success_rate")
        )
        if not agents:
            continue
        version = int(r.get("eval/weights_version", r.get("updates", 0)))
        at = made.get(version, r)
        points.append(
            point(
                at.get("time"),
                version,
                at.get("charts/env_steps"),
                {
                    a: {
                        "success_rate": r[f"eval/{a}/success_rate"],
                        "return": r.get(f"eval/{a}/return"),
                    }
                    for a in agents
                },
            )
        )
    trained = summary.get("trained") or {}
    if trained and rows:
        last = rows[-1]
        points.append(
            point(
                last.get("time"),
                last.get("updates"),
                last.get("charts/env_steps"),
                {
                    a: {"success_rate": r["success_rate"], "return": r["return_mean"]}
                    for a, r in trained.items()
                },
            )
        )
    return points


def run_result(run: Path, steps: int | None) -> dict[str, Any]:
    """One ``mpo train`` run: its counters, the final evaluations and the curve."""
    summary = read_json(run / "summary.json")
    rows = _metrics(run)
    out: dict[str, Any] = {"run": run.name, "finished": summary is not None}
    if summary is None:
        out["metrics_rows"] = len(rows)
        return out
    wall = float(summary.get("wall_seconds") or float("nan"))
    env_steps = int(summary.get("env_steps", 0))
    train_s = rows[-1].get("time") if rows else None
    out.update(
        {
            "env_steps": env_steps,
            "updates": summary.get("updates"),
            "wall_seconds": wall,
            "training_seconds": train_s,
            "env_steps_per_s": env_steps / train_s if train_s else float("nan"),
            "reached_budget": steps is None or env_steps >= steps,
            "counts": summary.get("counts"),
            "eval_episodes": summary.get("eval_episodes"),
        }
    )
    for key in ("untrained", "trained", "scripted"):
        out[key] = {
            a: {k: r.get(k) for k in ("success_rate", "ci95", "return_mean", "episodes")}
            for a, r in (summary.get(key) or {}).items()
        }
    out["curve"] = eval_curve(rows, summary)
    return out


def plot(sweep: list[dict[str, Any]], path: Path, title: str) -> bool:
    """Success rate and return against the scripted players over wall-clock, per M."""
    runs = [r for r in sweep if r.get("curve")]
    if not runs:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    agents = sorted({a for r in runs for p in r["curve"] for a in p if isinstance(p[a], dict)})
    fig, axes = plt.subplots(2, len(agents), figsize=(6 * len(agents), 8), squeeze=False)
    for j, agent in enumerate(agents):
        for i, (metric, label) in enumerate(
            (("success_rate", "success rate (%)"), ("return", "mean episode return"))
        ):
            ax = axes[i][j]
            scale = 100.0 if metric == "success_rate" else 1.0
            for r in runs:
                pts = [
                    (p["t"], p[agent][metric])
                    for p in r["curve"]
                    if agent in p and p["t"] is not None and p[agent].get(metric) is not None
                ]
                if pts:
                    xs, ys = zip(*pts, strict=True)
                    ax.plot(xs, [scale * y for y in ys], marker="o", label=f"M = {r['scenes']}")
            scripted = runs[0].get("scripted", {}).get(agent, {})
            if metric == "success_rate" and scripted.get("success_rate") is not None:
                ax.axhline(
                    scale * scripted["success_rate"], ls="--", color="grey", label="scripted"
                )
            ax.set(xlabel="wall-clock of training (s)", ylabel=label, title=f"{agent}: {label}")
            ax.grid(alpha=0.3)
            if i == 0 and j == 0:
                ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return True


def torch_info(path: Path) -> dict[str, Any]:
    import os
    import shutil
    import subprocess

    import torch

    info: dict[str, Any] = {
        "version": torch.__version__,
        "cuda_build": torch.version.cuda,
        "cuda_available": torch.cuda.is_available(),
        "cpus": os.cpu_count(),
    }
    if info["cuda_available"]:
        props = torch.cuda.get_device_properties(0)
        info["device_name"] = props.name
        info["device_count"] = torch.cuda.device_count()
        info["memory_gib"] = round(props.total_memory / 2**30, 1)
    smi = shutil.which("nvidia-smi")
    listed = None
    if smi:
        try:
            listed = subprocess.run(
                [smi, "-L"], capture_output=True, text=True, timeout=30
            ).stdout.strip()
        except (OSError, subprocess.SubprocessError) as err:
            listed = f"nvidia-smi failed: {err}"
    info["nvidia_smi"] = listed
    path.write_text(json.dumps(info, indent=2) + "\n")
    build = f"CUDA {info['cuda_build']} build" if info["cuda_build"] else "a CPU build"
    seen = f", {info['device_name']}" if info["cuda_available"] else ""
    print(
        f"torch {info['version']} ({build}); cuda available: {info['cuda_available']}{seen}; "
        f"nvidia-smi: {listed or 'none'}"
    )
    return info


def finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    probe = sub.add_parser("torch", help="which torch, and whether it sees a CUDA device")
    probe.add_argument("file", type=Path)
    rep = sub.add_parser("report", help="device_check.json and the PNG from a work folder")
    rep.add_argument("--work", type=Path, required=True)
    rep.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    if args.what == "torch":
        torch_info(args.file)
        return 0
    work, out = args.work, args.out
    settings = read_json(work / "settings.json") or {}
    steps = settings.get("steps")
    report: dict[str, Any] = {
        "settings": settings,
        "torch": read_json(work / "torch.json"),
        "stages": read_stages(work / "stages.tsv"),
    }
    update = {d: update_result(work / f"update_{d}.json") for d in ("cpu", "cuda")}
    cpu, cuda = update["cpu"] or {}, update["cuda"] or {}
    if finite(cpu.get("learner_samples_per_s")) and finite(cuda.get("learner_samples_per_s")):
        update["cuda_over_cpu"] = cuda["learner_samples_per_s"] / cpu["learner_samples_per_s"]
    report["update"] = update
    sweep = []
    for m in settings.get("scenes", []):
        run = work / "runs" / f"M{m}"
        sweep.append({"scenes": m, **run_result(run, steps)})
    report["sweep"] = sweep
    # the largest M with the learner on cpu, beside the same run with it on the GPU
    baseline = None
    if settings.get("baseline_run"):
        m = settings.get("baseline_scenes")
        baseline = {"scenes": m, **run_result(work / "runs" / settings["baseline_run"], steps)}
        on_gpu = next((r for r in sweep if r["scenes"] == m), {})
        if finite(baseline.get("env_steps_per_s")) and finite(on_gpu.get("env_steps_per_s")):
            baseline["gpu_over_cpu_env_steps_per_s"] = (
                on_gpu["env_steps_per_s"] / baseline["env_steps_per_s"]
            )
    report["baseline_cpu_learner"] = baseline
    out.mkdir(parents=True, exist_ok=True)
    png = out / "success_vs_wallclock.png"
    title = (
        f"USV duel, MPO, distributed, {steps:,} env steps per run: "
        f"the learned agents against the scripted players"
        if isinstance(steps, int)
        else "the learned agents against the scripted players"
    )
    report["plot"] = png.name if plot(sweep, png, title) else None
    (out / "device_check.json").write_text(json.dumps(report, indent=2, default=str) + "\n")
    for r in sweep:
        if r.get("finished") and finite(r.get("training_seconds")):
            rates = ", ".join(
                f"{a} {100 * v['success_rate']:.1f} %" for a, v in r["trained"].items()
            )
            print(
                f"M = {r['scenes']:>2}: {r['env_steps']:,} env steps in "
                f"{r['training_seconds']:.0f} s ({r['env_steps_per_s']:,.0f}/s); {rates}"
            )
        else:
            print(f"M = {r['scenes']:>2}: no summary (the run did not finish)")
    print(f"wrote {out / 'device_check.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
