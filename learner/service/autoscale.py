"""``mpo train --autoscale MIN:MAX``: how many scene workers to run, from the CPUs
the Ray cluster has free. No Ray here: the driver reads ``ray.available_resources()``
and ``ray.cluster_resources()`` and passes the numbers in.

The rule, re-evaluated every ``interval`` seconds::

    grow by what the free CPUs hold:        current + floor(free / scene_cpus)
    never beyond what the cluster holds:    floor(total / scene_cpus)
    and always within:                      [MIN, MAX]

A busy cluster (no CPU free) keeps the workers it has; the second line shrinks the
run when a node leaves. Workers that take no CPU (``scene_cpus`` 0) run MAX.
While workers just started are not yet placed, their CPUs may not show as taken,
so the rule waits for them (at most ``patience`` seconds: one that never gets a
node must not freeze the autoscaler).
"""

from __future__ import annotations

import math


def parse_range(text: str) -> tuple[int, int]:
    """``"MIN:MAX"`` -> ``(MIN, MAX)``; ``ValueError`` unless ``1 <= MIN <= MAX``."""
    low, sep, high = text.partition(":")
    try:
        lo, hi = int(low.replace("_", "")), int(high.replace("_", ""))
    except ValueError:
        raise ValueError(f"expected MIN:MAX (two integers), got {text!r}") from None
    if not sep or lo < 1 or hi < lo:
        raise ValueError(f"expected MIN:MAX with 1 <= MIN <= MAX, got {text!r}")
    return lo, hi


def target_scenes(
    current: int, free_cpus: float, total_cpus: float, scene_cpus: float, lo: int, hi: int
) -> int:
    """The number of scene workers the rule above wants."""
    if scene_cpus <= 0:
        return hi
    eps = 1e-9  # 0.1 + 0.2 free CPUs hold three workers of 0.1
    grown = current + math.floor(max(free_cpus, 0.0) / scene_cpus + eps)
    fits = math.floor(total_cpus / scene_cpus + eps)
    return max(lo, min(grown, fits, hi))


class Autoscaler:
    """When to apply ``target_scenes``: every ``interval`` seconds, once the workers
    are placed (or ``patience`` seconds after the last change)."""

    def __init__(
        self,
        lo: int,
        hi: int,
        scene_cpus: float,
        interval: float = 5.0,
        patience: float = 30.0,
    ):
        self.lo, self.hi, self.scene_cpus = lo, hi, scene_cpus
        self.interval, self.patience = interval, patience
        self._next = float("-inf")
        self._changed_at = float("-inf")

    def due(self, now: float, placed: bool) -> bool:
        """Time to decide: ``interval`` seconds since the last decision, and the workers
        placed (or ``patience`` seconds since the last change)."""
        return now >= self._next and (placed or now >= self._changed_at + self.patience)

    def decide(self, now: float, current: int, free_cpus: float, total_cpus: float) -> int:
        """The wanted worker count (``target_scenes``), remembered as a decision at ``now``."""
        self._next = now + self.interval
        want = target_scenes(current, free_cpus, total_cpus, self.scene_cpus, self.lo, self.hi)
        if want != current:
            self._changed_at = now
        return want
