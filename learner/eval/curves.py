"""The evaluation curve of a run, read from its ``metrics.jsonl`` rows: the points
logged during training against fixed opponents (``eval/...``), when a bar was first
crossed, and whether any training episode succeeded at all."""

from __future__ import annotations

from typing import Any


def eval_curve(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows that hold an evaluation, reduced to their ``eval/`` values, ``time``,
    ``updates`` and ``env_steps``."""
    return [
        {k: v for k, v in r.items() if k.startswith("eval/") or k in ("time", "updates")}
        | {"env_steps": r["charts/env_steps"]}
        for r in rows
        if any(k.startswith("eval/") for k in r)
    ]


def first_crossing(
    rows: list[dict[str, Any]],
    name: str,
    bar: float,
    key: str = "success_rate",
    strict: bool = False,
) -> dict[str, Any] | None:
    """The first row whose ``eval/<name>/<key>`` is at or above ``bar`` (above, with
    ``strict``): its ``env_steps``, ``seconds`` (the row's time) and ``rate`` (the value);
    ``None`` if no row reaches it."""
    for row in rows:
        value = row.get(f"eval/{name}/{key}")
        if value is not None and (value > bar if strict else value >= bar):
            return {"env_steps": row["charts/env_steps"], "seconds": row["time"], "rate": value}
    return None


def success_seen(rows: list[dict[str, Any]]) -> bool:
    """Whether any training episode of the run succeeded: a ``<policy>/charts/success_rate``
    above 0 in some row (``None``, 0 and absent alike: none seen). An env that reports no
    success (gymnasium's MuJoCo tasks) never shows one."""
    return any(
        (value or 0) > 0
        for r in rows
        for key, value in r.items()
        if key.endswith("/charts/success_rate")
    )
