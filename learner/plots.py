"""Figures from a run's ``metrics.jsonl``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def plot_learning_curve(rows: list[dict[str, Any]], path: str | Path) -> Path:
    """Mean episode return and success rate per policy against env steps."""
    path = Path(path)
    fig, (ax_r, ax_s) = plt.subplots(1, 2, figsize=(11, 4), dpi=100)
    steps = [r["charts/env_steps"] for r in rows]
    pids = sorted(
        {k.split("/")[0] for r in rows for k in r if k.endswith("/charts/episodic_return")}
    )
    for pid in pids:
        ret = [r.get(f"{pid}/charts/episodic_return") for r in rows]
        suc = [r.get(f"{pid}/charts/success_rate") for r in rows]
        ax_r.plot(steps, ret, label=pid)
        ax_s.plot(steps, [100 * s if s is not None else None for s in suc], label=pid)
    ax_r.set(xlabel="env steps", ylabel="mean episode return", title="return per policy")
    ax_s.set(
        xlabel="env steps",
        ylabel="success rate (%)",
        title="success rate per policy",
        ylim=(-2, 102),
    )
    for ax in (ax_r, ax_s):
        ax.grid(alpha=0.3)
        if pids:
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
