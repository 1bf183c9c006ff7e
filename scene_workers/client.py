"""A scene that talks to the learner over gRPC: any plain Python process can
host one (``mpo scene --connect``); the Ray scene worker wraps this class.

Three threads: the scene loop (plays episodes with the newest actors it has,
picking up new weights between episodes), the weights stream (keeps the newest
published version), and the push stream (sends finished episodes). Episodes
wait in a small queue; when the learner is slow the queue fills and the scene
waits (backpressure, no unbounded memory).

Flow control: the weights stream asks for credits (``credits=True``), and the scene
starts an episode only when the learner has promised room for it (``Weights.credit``:
episode indexes below ``until``), so no episode it plays is refused as overflow; it
waits for credit otherwise (``credit_waits``, ``credit_wait_seconds``). A learner that
sends no credit (an older one) gets the old protocol: pause on its ``buffer_full``
notice until the next version.

Delivery: a push call carries at most ``ack_every`` episodes (or ``ack_seconds``
of them) and then ends; its reply says the learner has taken every one of them.
Until then they stay unacknowledged. If the connection drops, both streams
retry with exponential backoff until the learner answers again, and the next
push call sends every unacknowledged episode first; the learner drops the ones
it already has (same incarnation and index), so nothing is lost or trained twice.
(A fixed window of the last few episodes is not enough: gRPC and the kernel hold
tens of sent episodes in their buffers when a connection breaks.) The reader
gRPC keeps for a failed call may still wait on the queue; it takes nothing once
a newer call started (``_attempt``).
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections import deque
from typing import Any

import grpc

from learner.contract.client import LearnerClient
from learner.contract.mapping import PolicyMapping
from learner.contract.runner import SceneRunner
from learner.contract.seating import Seating
from learner.contract.wire import decode_plan, decode_weights, encode_episode

log = logging.getLogger(__name__)
RETRYABLE = (
    grpc.StatusCode.UNAVAILABLE,
    grpc.StatusCode.DEADLINE_EXCEEDED,
    grpc.StatusCode.CANCELLED,
    grpc.StatusCode.UNKNOWN,
    grpc.StatusCode.INTERNAL,
)


class Backoff:
    def __init__(self, first: float = 0.1, most: float = 5.0):
        self.first, self.most, self.delay = first, most, first

    def wait(self, stop: threading.Event) -> None:
        stop.wait(self.delay)
        self.delay = min(self.delay * 2, self.most)

    def reset(self) -> None:
        self.delay = self.first


class SceneClient:
    def __init__(
        self,
        env,
        mapping: PolicyMapping,
        scene_id: int,
        seed: int,
        address: str,
        token: str,
        tls_ca: str = "",
        worker_id: str | None = None,
        queue_size: int = 1,
        ack_every: int = 64,
        ack_seconds: float = 2.0,
        connect_timeout: float = 120.0,
        seating: Seating | None = None,
        credits: bool = True,
        **runner_kwargs: Any,
    ):
        self.worker_id = worker_id or f"scene-{scene_id}"
        self.runner = SceneRunner(
            env, mapping, scene_id, seed, worker_id=self.worker_id, **runner_kwargs
        )
        self.client = LearnerClient(address, token, tls_ca)
        self._token, self._tls_ca = token, tls_ca
        # bumped by retarget(): the episodes of an older learner are dropped, and the scene
        # takes its episode numbering from the new one before it plays again
        self._generation = 0
        self._have = -1  # the newest weights version the weights stream has
        self.seating = seating  # the league's seats (weights' plan) -> run_episode's kwargs
        self.plan: list[dict[str, str]] = []
        self.snapshots: dict[str, Any] = {}  # league snapshots the plan names, by player id
        self.incarnation = uuid.uuid4().hex
        self.stop_event = threading.Event()
        self.done = threading.Event()
        self.finish = threading.Event()  # stop after the current episode, pushing it
        # played episodes not yet taken by a push call, at most queue_size of them
        self._outbox: deque = deque()
        self._queue_size = queue_size
        self._closed = False  # no more episodes: the push call ends when the outbox is empty
        self._attempt = 0  # the current push call; the readers of older ones take nothing
        self._unacked: list = []  # taken by push calls whose reply has not come
        self.ack_every, self.ack_seconds = ack_every, ack_seconds
        self._pending = None  # newest pb.Weights not yet applied
        self._lock = threading.Lock()
        self._version_seen = threading.Condition(self._lock)
        self._outbox_changed = threading.Condition(self._lock)
        self._latest_version = -1
        self._paused_at: int | None = None  # the buffer was full at this version: wait for more
        self.credits = credits  # ask the learner for credits
        self._credit_until: int | None = None  # may start episodes below it; None: no credits
        self._have_weights = threading.Event()
        self.connect_timeout = connect_timeout
        # episodes: played to the end; pushed: handed to a push call (once each); resent:
        # handed again after a failed call; accepted / stale / overflow: the replies' counts
        self.stats: dict[str, Any] = {
            "episodes": 0,
            "env_steps": 0,
            "pushed": 0,
            "resent": 0,
            "accepted": 0,
            "overflow": 0,
            "stale": 0,
            "reconnects": 0,
            "refused": 0,
            "weights_versions": 0,
            "pauses": 0,
            "credit_waits": 0,  # episodes that waited for the learner's promise of room
            "credit_wait_seconds": 0.0,
            "retargets": 0,  # learners this scene was moved to (a restarted learner)
            "dropped_at_retarget": 0,  # episodes of the old learner never sent to the new one
        }

    # -- threads --------------------------------------------------------------
    def _weights_loop(self) -> None:
        backoff = Backoff()
        while not self.stop_event.is_set():
            try:
                with self._lock:
                    generation, have = self._generation, self._have
                stream = self.client.weights(self.worker_id, have, self.credits)
                for msg in stream:
                    with self._lock:
                        if generation != self._generation:  # an old learner's stream
                            stream.cancel()
                            break
                        backoff.reset()
                        if msg.HasField("credit"):
                            self._credit_until = msg.credit.until
                            self._version_seen.notify_all()
                            if not msg.actors:
                                continue  # a credit notice
                        if msg.buffer_full:
                            # (no credits) the buffer is full: an episode pushed before the
                            # next version would be refused as overflow, so the scene pauses
                            self._paused_at = msg.version
                            self.stats["pauses"] += 1
                            continue
                        self._pending = msg
                        self._have = msg.version
                        self._latest_version = msg.version
                        self._version_seen.notify_all()
                        self._have_weights.set()
                    self.stats["weights_versions"] += 1
                    if msg.done:
                        self.done.set()
                        return
                    if self.stop_event.is_set():
                        stream.cancel()
                        return
            except grpc.RpcError as err:
                if self.stop_event.is_set():
                    return
                if err.code() == grpc.StatusCode.UNAUTHENTICATED:
                    log.error("%s: the learner refused our token", self.worker_id)
                    self.stop_event.set()
                    return
                self.stats["reconnects"] += 1
            backoff.wait(self.stop_event)

    def _messages(self, attempt: int):
        """The request iterator of push call ``attempt``: the unacknowledged episodes, then
        new ones, until it carried ``ack_every`` (or ``ack_seconds`` went by with at least
        one), the outbox closed empty, or the call failed (a newer attempt started)."""
        with self._lock:
            carried = list(self._unacked)
        self.stats["resent"] += len(carried)
        yield from carried
        deadline = time.monotonic() + self.ack_seconds
        while len(carried) < self.ack_every:
            with self._lock:
                while not self._outbox and not self._closed and self._attempt == attempt:
                    if carried and time.monotonic() >= deadline:
                        return  # end the call: its reply acknowledges what it carried
                    self._outbox_changed.wait(0.1 if carried else 0.5)
                if self._attempt != attempt or not self._outbox:
                    return  # the reader of a failed call, or all sent
                msg = self._outbox.popleft()
                self._unacked.append(msg)
                self._outbox_changed.notify_all()
            carried.append(msg)
            self.stats["pushed"] += 1
            yield msg

    def _push_loop(self) -> None:
        backoff = Backoff()
        while True:
            with self._lock:
                if self._closed and not self._outbox and not self._unacked:
                    return  # everything played was acknowledged
                attempt = self._attempt
            try:
                summary = self.client.push(self._messages(attempt))
            except grpc.RpcError as err:
                with self._lock:
                    self._attempt += 1  # its reader, if still waiting, takes nothing more
                    self._outbox_changed.notify_all()
                code = err.code()
                if code in RETRYABLE and not self.stop_event.is_set():
                    self.stats["reconnects"] += 1
                    self._reach_learner(backoff)
                    continue
                if self.stop_event.is_set() and code in RETRYABLE:
                    return
                # refused (INVALID_ARGUMENT, RESOURCE_EXHAUSTED, UNAUTHENTICATED): the
                # episode that caused it is lost, and those after it in that call
                self.stats["refused"] += 1
                log.warning(
                    "%s: learner refused an episode: %s %s", self.worker_id, code, err.details()
                )
                with self._lock:
                    self._unacked.clear()
                if code == grpc.StatusCode.UNAUTHENTICATED:
                    self.stop_event.set()
                    return
                backoff.wait(self.stop_event)
                continue
            with self._lock:
                self._attempt += 1
                self._unacked.clear()  # the reply: the learner took every one of them
            self.stats["accepted"] += summary.accepted
            self.stats["stale"] += summary.stale
            self.stats["overflow"] += summary.overflow

    def _reach_learner(self, backoff: Backoff) -> None:
        """After a failed push call: wait, growing the delay, until the learner answers a
        status call; then the next outage starts from the first delay again."""
        while not self.stop_event.is_set():
            backoff.wait(self.stop_event)
            try:
                self.client.status(timeout=5.0)
            except grpc.RpcError as err:
                if err.code() not in RETRYABLE:
                    return  # the push call says what is wrong
                self.stats["reconnects"] += 1
                continue
            backoff.reset()
            return

    def _put(self, msg) -> None:
        """Hand a played episode to the push thread; wait while the outbox is full."""
        with self._lock:
            while len(self._outbox) >= self._queue_size and not self.stop_event.is_set():
                self._outbox_changed.wait(0.2)
            if not self.stop_event.is_set():
                self._outbox.append(msg)
                self._outbox_changed.notify_all()

    # -- the scene loop -------------------------------------------------------
    def _start_index(self) -> int:
        """Continue the episode numbering the learner has seen from this worker."""
        deadline = time.monotonic() + self.connect_timeout
        backoff = Backoff()
        while not self.stop_event.is_set():
            try:
                status = self.client.status(timeout=5.0)
                for w in status.workers:
                    if w.worker_id == self.worker_id:
                        return int(w.next_episode_index)
                return 0
            except grpc.RpcError as err:
                if err.code() == grpc.StatusCode.UNAUTHENTICATED or time.monotonic() > deadline:
                    raise
                backoff.wait(self.stop_event)
        return 0

    def _stopping(self) -> bool:
        return self.stop_event.is_set() or self.finish.is_set()

    def _stopping_or_done(self) -> bool:
        return self._stopping() or self.done.is_set()

    def _wait_for_room(self) -> None:
        """Before an episode: with credits, wait until the learner promised room for it
        (counted); without, wait while a ``buffer_full`` notice pauses the scene."""
        with self._lock:
            generation = self._generation  # a retarget() ends the wait: the caller sees it
            if self._credit_until is None:
                while (
                    self._paused_at is not None
                    and self._latest_version <= self._paused_at
                    and not self._stopping_or_done()
                    and generation == self._generation
                ):
                    self._version_seen.wait(0.1)
                self._paused_at = None
                return
            if self._credit_until > self.runner.episode_index:
                return
            since = time.monotonic()
            while (
                self._credit_until <= self.runner.episode_index
                and not self._stopping_or_done()
                and generation == self._generation
            ):
                self._version_seen.wait(0.1)
            self.stats["credit_waits"] += 1
            self.stats["credit_wait_seconds"] += time.monotonic() - since

    def _apply_weights(self) -> None:
        with self._lock:
            msg, self._pending = self._pending, None
        if msg is not None and msg.version != self.runner.version:
            version, weights, _ = decode_weights(msg)
            self.snapshots = {p: w for p, w in weights.items() if "@" in p}
            self.plan = decode_plan(msg)
            self.runner.set_weights(weights, version)

    def _episode_kwargs(self) -> dict[str, Any]:
        """The league's seats for the next episode (``{}``: no league, all newest)."""
        if not self.plan or self.seating is None:
            return {}
        seats = self.plan[self.runner.episode_index % len(self.plan)]
        try:
            return self.seating.kwargs(seats, self.runner.scene_id, self.snapshots)
        except KeyError as err:  # a seat this scene cannot play: all newest instead
            log.warning("%s: league seats %s: %s", self.worker_id, seats, err)
            return {}

    def _wait_serving(self) -> bool:
        """``LearnerClient.wait_serving`` of the learner this scene talks to; a
        ``retarget()`` meanwhile (a restarted learner) starts the wait again on the new one."""
        while True:
            generation, client = self._generation, self.client

            def moved(generation: int = generation) -> bool:
                return self._generation != generation

            try:
                if client.wait_serving(self.connect_timeout, lambda: self._stopping() or moved()):
                    return True
            except ValueError:  # its channel was closed by retarget()
                if not moved():
                    raise
            if not moved():
                return False

    def run(self) -> dict[str, Any]:
        """Play and push episodes until the learner says the run is done, or ``stop()``.
        First wait (``connect_timeout``) for the learner's health service to say SERVING:
        ``LearnerUnavailable`` if it does not; NOT_SERVING (its run is over) or a stop
        meanwhile: play nothing."""
        if not self._wait_serving():
            if not self._stopping():  # NOT_SERVING: the learner's run is over
                log.info("%s: the learner is not serving (its run is over)", self.worker_id)
                self.done.set()
            self.client.close()
            return dict(self.stats)
        self.runner.episode_index = self._start_index()
        threads = [
            threading.Thread(target=self._weights_loop, daemon=True, name="weights"),
            threading.Thread(target=self._push_loop, daemon=True, name="push"),
        ]
        for t in threads:
            t.start()
        while not self._have_weights.wait(0.2):
            if self.stop_event.is_set():
                break
        synced = 0  # the generation (learner) whose numbering the scene follows
        try:
            while not (self.done.is_set() or self.stop_event.is_set() or self.finish.is_set()):
                synced = self._follow_retarget(synced)
                self._wait_for_room()
                if self._stopping_or_done():
                    break
                if self._generation != synced:
                    continue
                self._apply_weights()
                index = self.runner.episode_index
                ep = self.runner.run_episode(**self._episode_kwargs())
                self.stats["episodes"] += 1
                self.stats["env_steps"] += ep.num_steps
                if self._generation != synced:  # played for a learner that is gone
                    self.stats["dropped_at_retarget"] += 1
                    continue
                self._put(encode_episode(ep, self.incarnation, index, packed=True))
        finally:
            with self._lock:
                self._closed = True
                self._outbox_changed.notify_all()
            threads[1].join(timeout=10)
            self.stop_event.set()
            threads[0].join(timeout=2)
            self.client.close()
        return dict(self.stats)

    def retarget(self, address: str) -> None:
        """Talk to the learner at ``address`` from now on: a restarted learner, resumed from
        its last checkpoint. What this scene holds for the old one (queued, unacknowledged,
        and the episode in play, whose weights the new learner may never have had) is
        dropped and counted (``dropped_at_retarget``); the scene waits for the new
        learner's weights and takes its episode numbering from it before it plays again."""
        old = self.client
        with self._lock:
            self.client = LearnerClient(address, self._token, self._tls_ca)
            self._generation += 1
            self._have, self._latest_version, self._paused_at = -1, -1, None
            self._pending = None  # the old learner's newest weights, not applied yet
            if self._credit_until is not None:
                self._credit_until = -1  # no promise until the new learner makes one
            self.stats["dropped_at_retarget"] += len(self._outbox) + len(self._unacked)
            self._outbox.clear()
            self._unacked.clear()
            self._attempt += 1  # the reader of a call to the old learner takes nothing more
            self._have_weights.clear()
            self._outbox_changed.notify_all()
            self._version_seen.notify_all()
        self.stats["retargets"] += 1
        old.close()  # its calls end (CANCELLED) and are made again to the new learner

    def _follow_retarget(self, synced: int) -> int:
        """After ``retarget()``: wait for the new learner's weights, and number the next
        episode as the new learner expects (its checkpoint's count of this worker's
        episodes); the generation now followed."""
        while True:
            generation = self._generation
            if generation == synced:
                return synced
            while not self._have_weights.wait(0.2):
                if self._stopping_or_done():
                    return generation
            self.runner.episode_index = self._start_index()
            synced = generation

    def stop(self) -> None:
        """Finish the current episode, push it and everything queued, then return."""
        self.finish.set()
