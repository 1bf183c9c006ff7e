"""What the learner core keeps about each scene worker, and where it reports numbers."""

from __future__ import annotations

import time
from collections import Counter
from typing import Any, Protocol


class MetricsSink(Protocol):
    """Where the core reports numbers (the Ray actor sends them to ``ray.util.metrics``)."""

    def episode(self, worker_id: str, steps: int, episodes: int = 1) -> None: ...
    def rejected(self, reason: str) -> None: ...
    def update(self, row: dict[str, Any], status: dict[str, Any]) -> None: ...


class NoMetrics:
    def episode(self, worker_id: str, steps: int, episodes: int = 1) -> None:
        pass

    def rejected(self, reason: str) -> None:
        pass

    def update(self, row: dict[str, Any], status: dict[str, Any]) -> None:
        pass


class WorkerRecord:
    __slots__ = (
        "incarnation",
        "episodes",
        "next_index",
        "restarts",
        "last_seen",
        "steps",
        "removed",
        "ended",
    )

    def __init__(self) -> None:
        self.incarnation = ""
        self.ended: set[str] = set()  # incarnations replaced by a newer one: processes gone
        self.episodes = 0
        self.steps = 0
        self.next_index = 0
        self.restarts = 0
        self.last_seen = time.monotonic()
        self.removed = False  # scaled away (until a new one of that name connects)

    def as_dict(self, now: float) -> dict[str, Any]:
        """The worker's line of ``LearnerCore.status()["workers"]``."""
        return {
            "episodes": self.episodes,
            "steps": self.steps,
            "next_episode_index": self.next_index,
            "restarts": self.restarts,
            "last_seen_seconds_ago": now - self.last_seen,
            "removed": self.removed,
        }


def placement_view(
    placement: dict[str, dict[str, Any]], workers: dict[str, WorkerRecord]
) -> dict[str, dict[str, Any]]:
    """``Status.placement``: the node, host and pid of each process of the run. A scene
    worker's record names the incarnation it was taken in; one whose process the learner
    saw replaced (Ray restarted it, and the driver has not placed the new one yet) is left
    out rather than shown with the pid of a process that is gone."""
    view = {}
    for name, where in placement.items():
        where = dict(where)
        incarnation = where.pop("incarnation", "")
        worker = workers.get(name)
        if incarnation and worker is not None and incarnation in worker.ended:
            continue
        view[name] = where
    return view


def saved_counts(counts: Counter, rejected_by_reason: Counter, buffered: int) -> dict[str, Any]:
    """The episode accounting a checkpoint keeps, so that a resumed run's counts (and its
    ``summary.json``) cover the whole run. The ``buffered`` episodes the learner holds at the
    checkpoint go with its process: the resumed learner counts them lost, not received."""
    kept = dict(counts)
    kept["received"] = kept.get("received", 0) - buffered
    kept["lost"] = kept.get("lost", 0) + buffered
    return {"counts": kept, "rejected_by_reason": dict(rejected_by_reason)}


def restore_counts(saved: dict[str, Any] | None, counts: Counter, rejected: Counter) -> None:
    """Put back what ``saved_counts`` kept (``None``: a checkpoint from before it did)."""
    if saved:
        counts.clear()
        counts.update(saved["counts"])
        rejected.clear()
        rejected.update(saved["rejected_by_reason"])


def removal_record(worker_id: str, received: int, stats: dict[str, Any] | None) -> dict[str, Any]:
    """How a worker scaled away ended (``Status.removed``): its last episode finished or
    abandoned, from its ``stop()`` stats and the ``received`` episodes the learner has of
    it; no stats (it did not answer and was killed mid-episode): one episode abandoned."""
    if stats is None or stats.get("error") or "episode_index" not in stats:
        played = pushed = -1
        abandoned = 1  # the episode it was playing; what it held unsent is unknown
    else:
        played, pushed = int(stats["episodes"]), int(stats["pushed"])
        abandoned = max(int(stats["episode_index"]) - received, 0)
    return {
        "worker_id": worker_id,
        "last_episode": "abandoned" if abandoned else "finished",
        "episodes": played,
        "pushed": pushed,
        "abandoned": abandoned,
    }
