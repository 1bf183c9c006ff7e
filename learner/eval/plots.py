"""Figures from a run's ``metrics.jsonl``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import EngFormatter  # noqa: E402

from learner.eval.curves import success_seen  # noqa: E402


def plot_learning_curve(
    rows: list[dict[str, Any]], path: str | Path, scripted: dict[str, Any] | None = None
) -> Path:
    """Mean episode return and success rate per policy in its training games against env
    steps (a rolling mean over ``smoothing_window`` updates, the raw values faint behind
    it), and, when the run evaluated during training, each agent's success rate against
    the scripted players with its 95 % band (``scripted``: their own rates, as lines).

    No success panel when no training episode of the run succeeded: an env that reports
    no success (gymnasium's MuJoCo tasks, say) would draw an empty one; the return
    panel's title says so instead."""
    path = Path(path)
    agents = sorted(
        {k.split("/")[1] for r in rows for k in r if k.startswith("eval/") and "success" in k}
    )
    steps = [r["charts/env_steps"] for r in rows]
    pids = sorted(
        {k.split("/")[0] for r in rows for k in r if k.endswith("/charts/episodic_return")}
    )
    succeeded = success_seen(rows)
    panels = 1 + succeeded + bool(agents)
    fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 4), dpi=100, squeeze=False)
    axes = list(axes[0])
    ax_r = axes[0]
    for i, pid in enumerate(pids):
        returns = [r.get(f"{pid}/charts/episodic_return") for r in rows]
        _smoothed(ax_r, steps, returns, pid, f"C{i}")
    title = "return (self-play)" if succeeded else "return (self-play; no episode succeeded)"
    ax_r.set(xlabel="env steps", ylabel="mean episode return", title=title)
    if succeeded:
        ax_s = axes[1]
        for i, pid in enumerate(pids):
            suc = [r.get(f"{pid}/charts/success_rate") for r in rows]
            _smoothed(ax_s, steps, [100 * s if s is not None else None for s in suc], pid, f"C{i}")
        ax_s.set(
            xlabel="env steps",
            ylabel="success rate (%)",
            title="success rate (self-play)",
            ylim=(-2, 102),
        )
    if agents:
        _eval_panel(axes[-1], rows, agents, scripted or {})
    for ax in axes:
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 1.5M, not 1.5 and 1e6
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def smoothing_window(points: int) -> int:
    """The rolling mean's window for a curve of ``points`` points: a twentieth of them
    (1, no smoothing, under 40 points), so that a long run's curve is as smooth as a short
    one's."""
    return max(1, points // 20)


def rolling_mean(values: list[float], window: int) -> list[float]:
    """The mean of each value and the ``window - 1`` before it (of those there are, at the
    start): a trailing rolling mean, as TensorBoard's and W&B's smoothing lags."""
    import numpy as np

    sums = np.cumsum(np.concatenate([[0.0], np.asarray(values, float)]))
    ends = np.arange(1, len(values) + 1)
    starts = np.maximum(ends - window, 0)
    return list((sums[ends] - sums[starts]) / (ends - starts))


def _smoothed(ax, x: list[float], y: list[float | None], label: str, color: str) -> None:
    """The rolling mean of ``y`` (``smoothing_window`` points; the points without a value
    left out) as the line, named with its window, the raw points faint behind it."""
    pts = [(a, b) for a, b in zip(x, y, strict=True) if b is not None]
    if not pts:
        return
    xs, ys = (list(v) for v in zip(*pts, strict=True))
    window = smoothing_window(len(ys))
    if window == 1:
        ax.plot(xs, ys, color=color, label=label)
        return
    ax.plot(xs, ys, color=color, alpha=0.25, lw=0.8)
    smooth = rolling_mean(ys, window)
    ax.plot(xs, smooth, color=color, label=f"{label}, rolling mean of {window} updates")


def _eval_panel(ax, rows: list[dict[str, Any]], agents: list[str], scripted: dict) -> None:
    for i, agent in enumerate(agents):
        pts = [r for r in rows if f"eval/{agent}/success_rate" in r]
        x = [r["charts/env_steps"] for r in pts]
        color = f"C{i}"
        ax.plot(x, [100 * r[f"eval/{agent}/success_rate"] for r in pts], color=color, label=agent)
        ax.fill_between(
            x,
            [100 * r[f"eval/{agent}/ci95_low"] for r in pts],
            [100 * r[f"eval/{agent}/ci95_high"] for r in pts],
            color=color,
            alpha=0.15,
        )
        if agent in scripted:
            rate = 100 * scripted[agent]["success_rate"]
            ax.axhline(rate, color=color, ls="--", lw=1, label=f"scripted {agent} ({rate:.0f} %)")
    ax.set(
        xlabel="env steps",
        ylabel="success rate (%)",
        title="against the scripted players",
        ylim=(-2, 102),
    )


# x axis name -> (metrics.jsonl key, label)
X_AXES = {
    "env_steps": ("charts/env_steps", "env steps"),
    "time": ("time", "wall-clock (s)"),
    "updates": ("updates", "updates"),
}


def _grid_mean(runs: list[list[dict[str, Any]]], x_key: str, y_key: str, smooth: int):
    """Each run's ``y`` (rolling mean over ``smooth`` rows) on a common ``x`` grid up to
    the shortest run's end; returns (grid, mean, min, max) or None without data."""
    import numpy as np

    series = []
    for rows in runs:
        pts = [(r[x_key], r[y_key]) for r in rows if r.get(y_key) is not None and x_key in r]
        if len(pts) < 2:
            continue
        x, y = (np.asarray(v, float) for v in zip(*pts, strict=True))
        if smooth > 1:
            y = np.asarray(rolling_mean(list(y), smooth))
        series.append((x, y))
    if not series:
        return None
    end = min(x[-1] for x, _ in series)
    grid = np.linspace(max(x[0] for x, _ in series), end, 200)
    ys = np.stack([np.interp(grid, x, y) for x, y in series])
    return grid, ys.mean(0), ys.min(0), ys.max(0)


def policy_keys(runs: list[list[dict[str, Any]]]) -> list[str]:
    """Policy ids with a return curve in any of the runs, population members merged
    into their base id (``attacker.0``, ``attacker.1`` -> ``attacker``)."""
    keys = {
        k.split("/")[0].split(".")[0]
        for rows in runs
        for r in rows
        for k in r
        if k.endswith("/charts/episodic_return")
    }
    return sorted(keys)


def merge_members(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows with ``<base>/charts/...`` as the mean over population members."""
    out = []
    for r in rows:
        merged: dict[str, list[float]] = {}
        for k, v in r.items():
            if "/charts/" in k and isinstance(v, int | float):
                pid, _, rest = k.partition("/")
                merged.setdefault(f"{pid.split('.')[0]}/{rest}", []).append(v)
        out.append({**r, **{k: sum(v) / len(v) for k, v in merged.items()}})
    return out


def plot_curves(
    groups: dict[str, list[list[dict[str, Any]]]],
    path: str | Path,
    size: tuple[int, int] = (1600, 900),
    smooth: int = 5,
    title: str = "",
    xs: tuple[str, ...] = ("env_steps", "time"),
) -> Path:
    """One row per policy: mean episode return and success rate against each x axis of
    ``xs`` (env steps, wall-clock, updates); one line per group (a method, an M) = the
    mean over its runs (seeds), the min-max band shaded, as in the paper's Figs 6-9."""
    path = Path(path)
    groups = {label: [merge_members(rows) for rows in runs] for label, runs in groups.items()}
    pids = policy_keys([rows for runs in groups.values() for rows in runs])
    dpi = 100
    nrows = max(len(pids), 1)
    unknown = [x for x in xs if x not in X_AXES]
    if unknown:
        raise ValueError(f"plot_curves: unknown x axis {unknown}; known: {', '.join(X_AXES)}")
    fig, axes = plt.subplots(
        nrows, 2 * len(xs), figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi, squeeze=False
    )
    columns = [
        (X_AXES[x][0], metric, X_AXES[x][1], ylabel)
        for x in xs
        for metric, ylabel in (
            ("episodic_return", "mean episode return"),
            ("success_rate", "success rate (%)"),
        )
    ]
    for i, pid in enumerate(pids):
        for j, (x_key, metric, xlabel, ylabel) in enumerate(columns):
            ax = axes[i][j]
            scale = 100.0 if metric == "success_rate" else 1.0
            for label, runs in groups.items():
                got = _grid_mean(runs, x_key, f"{pid}/charts/{metric}", smooth)
                if got is None:
                    continue
                grid, mean, low, high = got
                (line,) = ax.plot(grid, scale * mean, label=f"{label} (n={len(runs)})")
                ax.fill_between(grid, scale * low, scale * high, color=line.get_color(), alpha=0.2)
            ax.set(xlabel=xlabel, ylabel=ylabel, title=f"{pid}: {ylabel}")
            if x_key == X_AXES["env_steps"][0]:  # 400k, not 400000: the ticks stay apart
                ax.xaxis.set_major_formatter(EngFormatter(sep=""))
            ax.grid(alpha=0.3)
            if i == 0 and j == 0:
                ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_trajectory(
    paths: dict[str, list[tuple[float, float]]],
    layout: dict[str, Any],
    path: str | Path,
    size: tuple[int, int] = (800, 800),
    marks: int = 6,
    title: str = "",
) -> Path:
    """Each agent's path seen from above, its position at ``marks`` evenly spaced time
    steps (numbered circles), the layout's circles (the target) and bounds (Fig 10)."""
    import numpy as np

    path = Path(path)
    dpi = 100
    fig, ax = plt.subplots(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    colours = {0: "tab:red", 1: "tab:blue", 2: "tab:orange", 3: "tab:purple"}
    for k, (agent, pts) in enumerate(paths.items()):
        xy = np.asarray(pts, float)
        colour = colours.get(k, None)
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.5, label=agent)
        at = np.linspace(0, len(xy) - 1, marks).round().astype(int)
        for n, t in enumerate(at):
            ax.scatter(*xy[t], s=90, facecolor="white", edgecolor=colour, zorder=3)
            ax.annotate(str(n + 1), xy[t], ha="center", va="center", fontsize=7, zorder=4)
    for c in layout.get("circles", []):
        ax.add_patch(
            plt.Circle(
                c["centre"], c["radius"], color="tab:green", alpha=0.35, label=c.get("label")
            )
        )
    if "bounds" in layout:
        x0, x1, y0, y1 = layout["bounds"]
        ax.set(xlim=(x0, x1), ylim=(y0, y1))
    ax.set_aspect("equal")
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
