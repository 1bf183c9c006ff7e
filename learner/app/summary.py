"""What both drivers print and write about a run: the progress bar's text and the
end-of-run table."""

from __future__ import annotations

from typing import Any


def progress_text(row: dict[str, Any]) -> str:
    """``v12 1,234 sps | attacker R -3.1 S 24% | defender ...`` for the bar."""
    parts = [f"v{row['updates']}", f"{row['charts/SPS']:,.0f} sps"]
    for key, value in row.items():
        if key.endswith("/charts/episodic_return"):
            pid = key.split("/")[0]
            rate = row.get(f"{pid}/charts/success_rate", float("nan"))
            parts.append(f"{pid} R {value:.2f} S {100 * rate:.0f}%")
    return " | ".join(parts)


def format_summary(summary: dict[str, Any]) -> str:
    """The end-of-run table: success rate per agent, untrained vs trained vs scripted."""
    lines = [
        f"env steps {summary['env_steps']:,}  updates {summary['updates']}  "
        f"wall {summary['wall_seconds']:.0f}s  eval episodes {summary['eval_episodes']}"
    ]
    for name, f in (summary.get("failed_workers") or {}).items():
        lines.append(f"scene worker {name} failed after {f['restarts']} restarts: {f['error']}")
    trained = summary.get("trained") or {}
    if not trained:
        return "\n".join(lines)
    lines.append(
        f"{'agent (vs scripted others)':<30}{'untrained':>10}{'trained':>10}{'scripted':>10}"
    )
    for agent in trained:
        cells = []
        for key in ("untrained", "trained", "scripted"):
            r = (summary.get(key) or {}).get(agent)
            cells.append(f"{100 * r['success_rate']:9.1f}%" if r else f"{'-':>10}")
        lines.append(f"{agent:<30}{''.join(cells)}")
    return "\n".join(lines)
