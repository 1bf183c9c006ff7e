"""Flow control by credits: the learner promises each weights stream room for a number of
episodes before they are played, so that a scene never plays one the buffer must refuse.

The room is the buffer's: ``runtime.buffer_rounds x steps_per_round`` env steps. Each
outstanding slot (granted, its episode not yet arrived) reserves ``reserve`` steps, the
longest of the last ``window`` episodes (before any arrived, ``first_reserve``; the
learner says a round, so the first grants are few but safe), and the ledger grants no
more slots than fit beside the buffered steps: ``buffered + outstanding x reserve <=
capacity``. When a slot's episode arrives, its
reservation becomes its real length in the buffer; when a round is taken the buffer is
empty and the room is granted again. A stream that leaves frees its slots. Free slots go
to the streams with the fewest outstanding, one at a time (water-filling), and among
those with as few, to the one served longest ago (round robin), so every stream gets its
share, as Sample Factory and IMPALA-style systems bound in-flight work. (With fewer free
slots than streams, a tie broken by a fixed order starves the streams last in it: a
worker's new process, whose stream is the newest, would wait for credit until the end.)

A grant is an episode index: the stream's worker may start its episodes numbered below
``until`` (``episode_index`` of ``protos/mpo.proto``, counted across reconnects and
restarts), so a lost or repeated notice changes nothing. An episode that arrives with an
index below its stream's ``until`` was promised; the learner buffers it even over the
limit (the reservation guessed its length short: the buffer passes its bound by at most
that guess's error). One without a promise (a client that ignores credits, or a stream
that left) meets the old refusal when the buffer and the promises fill the room.

If the room cannot hold a round beside a slot's reservation (``capacity < round_steps +
reserve``), the ledger grants up to ``round_steps + reserve`` instead: a round must always
be able to fill, or the learner would wait forever.

Pure: the caller holds the lock and passes the time (``now``, seconds) and the buffer.
"""

from __future__ import annotations

import heapq
from collections import deque
from dataclasses import dataclass
from typing import Any


@dataclass
class StreamCredit:
    """One weights stream's promise: its worker may start the episodes numbered below
    ``until``; ``next_index`` is one past the highest that arrived."""

    ticket: int  # which call of this worker holds it: a late leave of an older one is no-op
    next_index: int
    until: int
    waits: int = 0  # times it was left with no slot (it must wait to start an episode)
    wait_seconds: float = 0.0  # time it spent so, over all its waits
    waiting_since: float | None = None
    served: int = 0  # the ledger's count of slots granted when this stream last got one

    @property
    def outstanding(self) -> int:
        """Slots granted and not used up yet: episodes in play, queued, or still to start."""
        return max(self.until - self.next_index, 0)


class CreditLedger:
    def __init__(self, first_reserve: int, window: int = 256):
        self.first_reserve = max(int(first_reserve), 1)
        self._lengths: deque[int] = deque(maxlen=window)
        self.streams: dict[str, StreamCredit] = {}
        self._tickets = 0
        self.granted = 0  # slots granted in all, over the run
        self.promised = 0  # episodes that arrived under a promise
        self.unpromised = 0  # episodes that arrived without one (the refusal's to judge)
        self._left = {"waits": 0, "wait_seconds": 0.0}  # of streams that left

    # -- the reservation ----------------------------------------------------
    @property
    def reserve(self) -> int:
        """Env steps one outstanding slot holds: the longest recent episode."""
        return max(self._lengths) if self._lengths else self.first_reserve

    def outstanding(self) -> int:
        return sum(s.outstanding for s in self.streams.values())

    def reserved_steps(self) -> int:
        n = self.outstanding()
        return n * self.reserve if n else 0  # the door asks per episode: skip the max

    # -- streams ------------------------------------------------------------
    def join(self, worker_id: str, next_index: int) -> int:
        """A stream of ``worker_id`` asks for credit; its next episode is ``next_index``.
        It replaces any older stream of that worker (whose slots it inherits: the same
        worker's episodes in play count against them). Returns its ticket."""
        self._tickets += 1
        old = self.streams.get(worker_id)
        if old is not None:  # its waits stay in the run's totals
            self._left["waits"] += old.waits
            self._left["wait_seconds"] += old.wait_seconds
        start = max(next_index, old.next_index) if old else next_index
        self.streams[worker_id] = StreamCredit(
            self._tickets, start, max(start, old.until) if old else start
        )
        return self._tickets

    def leave(self, worker_id: str, ticket: int, now: float) -> bool:
        """The stream ended: its slots are free again. False if a newer stream of that
        worker holds the credit (or it left already)."""
        s = self.streams.get(worker_id)
        if s is None or s.ticket != ticket:
            return False
        self._end_wait(s, now)
        self._left["waits"] += s.waits
        self._left["wait_seconds"] += s.wait_seconds
        del self.streams[worker_id]
        return True

    def until(self, worker_id: str) -> int | None:
        s = self.streams.get(worker_id)
        return None if s is None else s.until

    # -- episodes -----------------------------------------------------------
    def arrive(self, worker_id: str, episode_index: int, steps: int) -> bool:
        """An episode of ``steps`` env steps arrived (not a duplicate): was it promised?"""
        self._lengths.append(int(steps))
        s = self.streams.get(worker_id)
        if s is None or episode_index < 0:
            self.unpromised += 1
            return False
        promised = episode_index < s.until
        s.next_index = max(s.next_index, episode_index + 1)
        if promised:
            self.promised += 1
        else:
            self.unpromised += 1
        return promised

    def skip(self, worker_id: str, episode_index: int) -> None:
        """An episode of the stream that will never be buffered (refused at the door): its
        slot is used up, and no reservation waits for it."""
        s = self.streams.get(worker_id)
        if s is not None and episode_index >= 0:
            s.next_index = max(s.next_index, episode_index + 1)

    # -- grants -------------------------------------------------------------
    def room(self, buffered_steps: int, capacity: int, round_steps: int) -> int:
        """Env steps the ledger may promise beside the buffer: the capacity, or a round and
        a slot where the capacity cannot hold both (so that a round can always fill)."""
        return max(capacity, round_steps + self.reserve) - buffered_steps

    def grant(
        self, buffered_steps: int, capacity: int, round_steps: int, now: float
    ) -> dict[str, int]:
        """Hand out the slots that fit in the room, to the streams with the fewest first.
        Returns the streams whose ``until`` grew, with the new value."""
        reserve = self.reserve
        free = self.room(buffered_steps, capacity, round_steps) // reserve - self.outstanding()
        changed: dict[str, int] = {}
        if free > 0 and self.streams:
            heap = [(s.outstanding, s.served, s.ticket, w) for w, s in self.streams.items()]
            heapq.heapify(heap)
            for _ in range(free):
                n, _, ticket, worker_id = heapq.heappop(heap)
                s = self.streams[worker_id]
                s.until = max(s.until, s.next_index) + 1
                self.granted += 1
                s.served = self.granted
                changed[worker_id] = s.until
                heapq.heappush(heap, (n + 1, s.served, ticket, worker_id))
        for s in self.streams.values():
            if s.outstanding == 0 and s.waiting_since is None:
                s.waits += 1
                s.waiting_since = now
            elif s.outstanding > 0:
                self._end_wait(s, now)
        return changed

    @staticmethod
    def _end_wait(s: StreamCredit, now: float) -> None:
        if s.waiting_since is not None:
            s.wait_seconds += now - s.waiting_since
            s.waiting_since = None

    # -- status -------------------------------------------------------------
    def worker_view(self, worker_id: str, now: float) -> dict[str, Any]:
        """One worker's credit for the status: slots outstanding, waits, seconds waited
        (the current wait included); zeros for a worker with no credit stream."""
        s = self.streams.get(worker_id)
        if s is None:
            return {"credit": 0, "credit_waits": 0, "credit_wait_seconds": 0.0}
        current = now - s.waiting_since if s.waiting_since is not None else 0.0
        return {
            "credit": s.outstanding,
            "credit_waits": s.waits,
            "credit_wait_seconds": s.wait_seconds + current,
        }

    def stats(self, now: float) -> dict[str, Any]:
        """The whole ledger, named as ``protos/mpo.proto``'s ``Credits``."""
        views = [self.worker_view(w, now) for w in self.streams]
        return {
            "streams": len(self.streams),
            "outstanding": self.outstanding(),
            "waiting": sum(1 for s in self.streams.values() if s.outstanding == 0),
            "reserve_steps": self.reserve,
            "granted": self.granted,
            # over the run: the streams here now and those that left
            "waits": self._left["waits"] + sum(v["credit_waits"] for v in views),
            "wait_seconds": self._left["wait_seconds"]
            + sum(v["credit_wait_seconds"] for v in views),
            "episodes_promised": self.promised,
            "episodes_unpromised": self.unpromised,
        }
