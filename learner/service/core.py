"""The learner service's logic, without gRPC or Ray: the global buffer, the
counts, the training loop, the weights it publishes, its checkpoints.

Every episode a worker sends ends in exactly one of: trained, stale (acted by
weights older than ``max_policy_lag`` versions when its round was trained),
rejected (at the door), duplicate (re-sent after a network drop), overflow
(the buffer was full), or still buffered when the run ends. Weights streams that ask
for credits (``learner.service.credits``) are promised room before their workers play:
their episodes are never refused as overflow; the refusal stays for the others.
``status()["episodes_received"]`` is their sum. Episodes that never arrive are
counted apart: lost (the worker process died mid-episode; on a resume, also those the
learner held at its checkpoint) and abandoned (a worker scaled away was stopped before its
last episode was played and pushed). Checkpoints keep the counts (``records.saved_counts``).

Collection and learning overlap: while ``update`` runs, new episodes go into a
fresh buffer and workers keep acting with the previous version.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, deque
from typing import Any

from learner.algo.factory import Algorithm
from learner.algo.schedule import TrainSchedule
from learner.contract.blocks import Block
from learner.contract.config import TrainConfig
from learner.contract.episode import Episode
from learner.contract.stats import round_stats
from learner.contract.wire import encode_weights
from learner.service import records
from learner.service.credits import CreditLedger
from learner.service.league_play import league_waits, make_league
from learner.service.records import MetricsSink, NoMetrics, WorkerRecord, removal_record
from learner.service.rundir import RunDir, checkpoint_due
from learner.service.validate import Rejected, block_fits, validate_episode

log = logging.getLogger(__name__)
PLAN_SIZE = 16  # episodes' seats sent with each weights version (the league's draws)


class LearnerCore:
    def __init__(
        self,
        cfg: TrainConfig,
        algo: Algorithm,
        problem,
        run: RunDir,
        metrics: MetricsSink | None = None,
        state: dict[str, Any] | None = None,
        elapsed: float = 0.0,
    ):
        """``elapsed``: seconds of the run before this core (the ``imitation`` warm start),
        counted in its wall-clock and its time limit."""
        self.cfg = cfg
        self.algo = algo
        self.problem = problem
        self.run = run
        self.metrics = metrics or NoMetrics()
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)  # buffer or weights changed
        self._buffer: deque[Episode] = deque()
        self._buffer_steps = 0
        self._max_buffer_steps = int(cfg.runtime.buffer_rounds * cfg.steps_per_round)
        # the most env steps the buffer ever held: below the limit plus one episode
        self.buffer_peak_steps = 0
        # promised room: a slot holds the longest recent episode, a round before the first
        self.credits = CreditLedger(first_reserve=cfg.steps_per_round)
        self.counts: Counter = Counter()
        self.rejected_by_reason: Counter = Counter()
        self.env_steps = 0  # accepted
        self.trained_env_steps = 0
        self.rounds = 0
        self.wall = 0.0
        self.workers: dict[str, WorkerRecord] = {}
        self.lags: deque = deque(maxlen=512)
        self._rate: deque = deque(maxlen=64)  # (time, accepted env steps)
        self.last_row: dict[str, Any] = {}
        self.done = False
        self.target_scenes = cfg.scenes
        self.placement: dict[str, dict[str, Any]] = {}  # "learner" / worker id -> its node
        self.removed: list[dict[str, Any]] = []  # workers scaled away, in order
        self.failed_workers: dict[str, dict[str, Any]] = {}  # given up on: error, restarts
        self._started = time.monotonic()
        self._wall_before = self.wall = float(elapsed)
        self.schedule = TrainSchedule.new(cfg.steps, cfg.time_limit)
        # None: newest against newest (for good, or until league.start_env_steps)
        self.league = make_league(cfg, problem.mapping)
        self._league_due = league_waits(cfg, 0)  # made in _start_league when due
        self._eval_row: dict[str, Any] = {}  # the driver's evaluation, for the next row
        self._training = 0  # episodes of the round being trained (status' identity)
        self._checkpointed = time.monotonic()  # when the last checkpoint was written
        self._checkpoint_seconds: float | None = None  # how long it took, for the next row
        if state is not None:
            self._restore(state)
        self.publish()

    # -- the door -------------------------------------------------------------
    def ingest(self, ep: Episode, incarnation: str = "", episode_index: int = -1) -> str:
        """Take one decoded episode: ``"accepted"``, ``"stale"``, ``"duplicate"`` or
        ``"overflow"``. Raises ``Rejected`` (counted).

        An episode its stream's credit promised is buffered. Any other meets a full buffer
        (``buffer_full``: the buffered steps and the promises fill the room) with a refusal
        at once (``"overflow"``) rather than making the pusher wait: an episode that waited
        would be trained two versions after the one that acted it, i.e. stale.
        ``buffer_full`` tells the weights streams without credits, whose workers then pause
        until the next version is out."""
        return self.ingest_batch([(ep, incarnation, episode_index)])[0]

    def ingest_block(self, block: Block) -> list[str]:
        """``ingest_batch`` of a block's episodes (``learner.contract.blocks``), checked all
        at once (``validate.block_fits``); if one of them does not fit, one by one, so that
        the first that does not is refused with its reason and those before it stand."""
        return self.ingest_batch(block.items, checked=self._block_fits(block))

    def ingest_batch(
        self,
        items: list[tuple[Episode, str, int]],
        values_checked: bool = False,
        checked: bool = False,
    ) -> list[str]:
        """``ingest`` of each ``(episode, incarnation, episode_index)`` in turn, under one
        lock: the results in order. At the first episode refused, those before it stand,
        it is counted and ``Rejected`` raised; the rest are not looked at. ``values_checked``:
        the caller found every float column finite (``validate.finite``); ``checked``: every
        episode fits the run (``validate.block_fits``)."""
        refused: tuple[Episode, int, Rejected] | None = None
        valid = items if checked else []
        for ep, incarnation, episode_index in () if checked else items:  # outside the lock:
            try:  # they read only the episode and the spaces
                self._validate(ep, values_checked)
            except Rejected as err:
                refused = (ep, episode_index, err)
                break
            valid.append((ep, incarnation, episode_index))
        with self._lock:
            results = [self._take(*item) for item in valid]
            if refused is not None:
                ep, episode_index, err = refused
                self._count_reject(err.reason)
                self.credits.skip(ep.worker_id, episode_index)  # its slot is used up
            self._grant()
            self._changed.notify_all()  # the trainer, and the weights streams: credit, pause
        accepted: dict[str, list[int]] = {}  # worker -> [episodes, env steps]: one call each
        for (ep, _, _), result in zip(valid, results, strict=True):
            if result == "accepted":
                n = accepted.setdefault(ep.worker_id, [0, 0])
                n[0] += 1
                n[1] += ep.num_steps
        for worker_id, (episodes, steps) in accepted.items():
            self.metrics.episode(worker_id, steps, episodes)
        if refused is not None:
            raise refused[2]
        return results

    def _validate(self, ep: Episode, values_checked: bool) -> None:
        validate_episode(
            ep,
            self.problem.specs,
            self.problem.mapping,
            self.algo.version,
            allow_scripted=self._allow_scripted,
            allow_snapshots=self.league is not None,
            values_checked=values_checked,
        )

    def _block_fits(self, block: Block) -> bool:
        return block_fits(
            block,
            self.problem.specs,
            self.problem.mapping,
            self.algo.version,
            allow_scripted=self._allow_scripted,
            allow_snapshots=self.league is not None,
        )

    @property
    def _allow_scripted(self) -> bool:
        return self.cfg.scripted_share() > 0 or self.cfg.league.scripted_ratio > 0

    def _take(self, ep: Episode, incarnation: str, episode_index: int) -> str:
        """Book one valid episode (under the lock)."""
        worker = self._see_worker(ep.worker_id, incarnation)
        if 0 <= episode_index < worker.next_index and incarnation == worker.incarnation:
            self.counts["duplicate"] += 1
            self.counts["received"] += 1
            return "duplicate"
        self.counts["received"] += 1
        if self.league is not None:
            try:
                self.league.record(ep)  # its result rates its players, stale or not
            except (KeyError, ValueError) as err:  # seats this league never issued
                log.warning("league: result of %s not booked: %s", ep.worker_id, err)
        if episode_index >= 0:
            worker.next_index = max(worker.next_index, episode_index + 1)
        steps = ep.num_steps
        worker.episodes += 1
        worker.steps += steps
        promised = self.credits.arrive(ep.worker_id, episode_index, steps)
        return self._book(ep, promised, steps)

    def _book(self, ep: Episode, promised: bool, steps: int) -> str:
        if self._too_stale(ep):
            self.counts["stale"] += 1
            self.counts["stale_steps"] += steps
            return "stale"
        if not promised and self.buffer_full:
            self.counts["overflow"] += 1
            self.counts["overflow_steps"] += steps
            return "overflow"
        self._buffer.append(ep)
        self._buffer_steps += steps
        self.buffer_peak_steps = max(self.buffer_peak_steps, self._buffer_steps)
        self.env_steps += steps
        self._rate.append((time.monotonic(), self.env_steps))
        return "accepted"

    def _grant(self) -> None:
        """Promise the room the buffer has left to the credit streams (under the lock)."""
        need = self.cfg.steps_per_round
        self.credits.grant(self._buffer_steps, self._max_buffer_steps, need, time.monotonic())

    def count_reject(self, reason: str) -> None:
        """Count a message refused before it could be decoded (or authenticated)."""
        with self._lock:
            self._count_reject(reason)

    def _count_reject(self, reason: str) -> None:
        self.counts["received"] += 1
        self.counts["rejected"] += 1
        self.rejected_by_reason[reason] += 1
        self.metrics.rejected(reason)

    def _see_worker(self, worker_id: str, incarnation: str) -> WorkerRecord:
        worker = self.workers.get(worker_id)
        if worker is None:
            worker = self.workers[worker_id] = WorkerRecord()
        if incarnation and incarnation != worker.incarnation:
            if worker.incarnation:  # a new process: the old one died mid-episode
                worker.restarts += 1
                worker.ended.add(worker.incarnation)
                self.counts["lost"] += 1
            worker.incarnation = incarnation
            worker.removed = False
        worker.last_seen = time.monotonic()
        return worker

    def worker_failed(self, worker_id: str, error: str, restarts: int) -> None:
        """The driver gave up on a worker: Ray restarted it ``restarts`` times and it died
        again (or its constructor raised). The run goes on with the others; the status
        names it, with the error."""
        with self._lock:
            self.failed_workers[worker_id] = {"error": error, "restarts": restarts}

    def place(self, name: str, where: dict[str, Any]) -> None:
        """Record where a process runs (``node_id``, ``hostname``, ``pid``, ``incarnation``)."""
        with self._lock:
            self.placement[name] = dict(where)

    def remove_worker(self, worker_id: str, stats: dict[str, Any] | None) -> dict[str, Any]:
        """A worker scaled away and ended: record whether its last episode was finished
        (every episode it started reached the learner) or abandoned, and count the
        abandoned ones (``episodes_abandoned``; like lost ones they never arrive).

        ``stats`` is what its ``stop()`` returned, taken after it was told to finish (so
        it started no episode after): ``episode_index`` episodes started, numbered across
        restarts like the learner's ``next_episode_index``. ``None``: it did not answer
        and was killed, mid-episode; one episode is counted abandoned."""
        with self._lock:
            worker = self.workers.get(worker_id)
            record = removal_record(worker_id, worker.next_index if worker else 0, stats)
            if worker is not None:
                worker.incarnation = ""  # a later one of that name is no restart
                worker.removed = True
            self.counts["abandoned"] += record["abandoned"]
            self.removed.append(record)
        return record

    def _lag(self, ep: Episode) -> int:
        return self.algo.version - min(t.version for t in ep.trajectories.values())

    def _too_stale(self, ep: Episode) -> bool:
        return self._lag(ep) > self.cfg.max_policy_lag

    # -- training -------------------------------------------------------------
    def _drop_stale(self) -> None:
        """Count out the buffered episodes that the next update may no longer use."""
        keep = deque()
        for ep in self._buffer:
            if self._too_stale(ep):
                self.counts["stale"] += 1
                self.counts["stale_steps"] += ep.num_steps
                self._buffer_steps -= ep.num_steps
            else:
                keep.append(ep)
        if len(keep) < len(self._buffer):
            self._grant()  # the room they held, to the credit streams: the round must fill
            self._changed.notify_all()
        self._buffer = keep

    def take_round(self, timeout: float | None = None) -> list[Episode] | None:
        """Wait until the buffer holds a round of fresh episodes (``steps_per_round`` env
        steps); take them all (at most ``buffer_rounds`` rounds). Leaving some behind would
        only make them stale by the next round."""
        deadline = None if timeout is None else time.monotonic() + timeout
        need = self.cfg.steps_per_round
        with self._lock:
            while True:
                left = None if deadline is None else max(deadline - time.monotonic(), 0.0)
                ok = self._changed.wait_for(lambda: self.done or self._buffer_steps >= need, left)
                if not ok or self.done:
                    return None
                self._drop_stale()
                if self._buffer_steps >= need:
                    break
            episodes, self._buffer, self._buffer_steps = list(self._buffer), deque(), 0
            self._training = len(episodes)  # neither buffered nor trained until booked
            self.lags.extend(self._lag(ep) for ep in episodes)
            self._grant()  # the room again, to the credit streams
            self._changed.notify_all()
            return episodes

    def train_once(self, timeout: float | None = None) -> dict[str, Any] | None:
        """One round: take, update, publish, log. ``None`` if no round came."""
        episodes = self.take_round(timeout)
        if episodes is None:
            return None
        steps = sum(ep.num_steps for ep in episodes)
        got = time.perf_counter()
        progress = self.schedule.progress(self.trained_env_steps, self.wall)
        ingest_only = self.cfg.runtime.ingest_only
        stats = {} if ingest_only else self.algo.update(episodes, progress)
        done = time.perf_counter()
        with self._lock:
            if self.league is not None and not ingest_only:
                self.league.after_update(self.algo.version, self.algo.actor_weights)
                stats.update(self.league.stats())
            stats.update(self._eval_row)
            self._eval_row = {}
            if self._checkpoint_seconds is not None:
                stats["charts/checkpoint_seconds"] = self._checkpoint_seconds
                self._checkpoint_seconds = None
            self.counts["trained"] += len(episodes)
            self._training = 0
            self.trained_env_steps += steps
            self.rounds += 1
            self._start_league()
            self.wall = time.monotonic() - self._started + self._wall_before
            limit = self.cfg.time_limit
            if self.trained_env_steps >= self.cfg.steps or (limit and self.wall >= limit):
                self.done = True
            row = {
                "charts/env_steps": self.trained_env_steps,
                "updates": self.algo.version,
                "episodes": self.counts["trained"],
                "time": self.wall,
                "charts/SPS": self._sps(),
                "charts/update_seconds": done - got,
                "charts/policy_lag": sum(self.lags) / max(len(self.lags), 1),
                "buffer/episodes": len(self._buffer),
                **round_stats(episodes),
                **stats,
            }
            self.last_row = row
        if not ingest_only:
            self.run.log(row)
            self.publish()
            since = time.monotonic() - self._checkpointed
            cfg = self.cfg
            if self.done or checkpoint_due(
                self.rounds, cfg.checkpoint_every, since, cfg.checkpoint_seconds
            ):
                self.checkpoint()
        elif self.done:
            self.publish()  # tell the workers the run is over
        self.metrics.update(row, self.status())
        return row

    def _start_league(self) -> None:
        """The league, once the run has trained ``league.start_env_steps``."""
        if self._league_due and not league_waits(self.cfg, self.trained_env_steps):
            self._league_due = False
            self.league = make_league(self.cfg, self.problem.mapping, self.trained_env_steps)
            if self.league is not None:
                log.info("league: starts at %d env steps", self.trained_env_steps)

    def train_forever(self, stop: threading.Event) -> None:
        while not stop.is_set() and not self.done:
            self.train_once(timeout=0.5)

    def stop(self) -> None:
        with self._lock:
            self.done = True
            self._changed.notify_all()

    # -- weights --------------------------------------------------------------
    def publish(self) -> None:
        """Serialise the current actors once; every weights stream sends these bytes."""
        weights, plan = self.algo.actor_weights(), []
        if self.league is not None:
            with self._lock:
                plan, snapshots = self.league.plan(PLAN_SIZE)
            weights.update(snapshots)
        msg = encode_weights(self.algo.version, weights, self.done, plan)
        data = msg.SerializeToString()
        with self._lock:
            self._weights = (self.algo.version, data, self.done)
            self._changed.notify_all()

    def weights(self) -> tuple[int, bytes, bool]:
        with self._lock:
            return self._weights

    @property
    def buffer_full(self) -> bool:
        """No room for an episode without a promise: the buffered steps and the steps
        promised to the credit streams fill the buffer's bound."""
        return self._buffer_steps + self.credits.reserved_steps() >= self._max_buffer_steps

    def wait_weights(
        self, have_version: int, timeout: float, full_told: bool = True
    ) -> tuple[int, bytes, bool, bool]:
        """``(version, bytes, done, buffer_full)`` once the published weights are newer than
        ``have_version``, the run is done, or (unless ``full_told``) the buffer is full."""
        with self._lock:
            self._changed.wait_for(
                lambda: (
                    self._weights[0] > have_version
                    or self._weights[2]
                    or (not full_told and self.buffer_full)
                ),
                timeout,
            )
            return (*self._weights, self.buffer_full)

    # -- credits --------------------------------------------------------------
    def join_credits(self, worker_id: str) -> int:
        """A weights stream of ``worker_id`` follows credits: its ticket for ``leave_credits``.
        It is granted what the room allows at once."""
        with self._lock:
            worker = self.workers.get(worker_id)
            ticket = self.credits.join(worker_id, worker.next_index if worker else 0)
            self._grant()
            self._changed.notify_all()
            return ticket

    def leave_credits(self, worker_id: str, ticket: int) -> None:
        """The stream ended: its slots go to the others (a no-op if a newer stream of that
        worker holds them, or it left already). Once the run is done the promises stand:
        the streams end with it, before the episodes in play arrive."""
        with self._lock:
            if not self.done and self.credits.leave(worker_id, ticket, time.monotonic()):
                self._grant()
                self._changed.notify_all()

    def wait_credit(
        self, worker_id: str, have_version: int, told: int, timeout: float
    ) -> tuple[int, bytes, bool, int]:
        """``(version, bytes, done, until)`` once the published weights are newer than
        ``have_version``, the run is done, or the worker's credit passed ``told``."""

        def until() -> int:
            u = self.credits.until(worker_id)
            return told if u is None else u

        with self._lock:
            self._changed.wait_for(
                lambda: self._weights[0] > have_version or self._weights[2] or until() > told,
                timeout,
            )
            return (*self._weights, until())

    # -- checkpoints ----------------------------------------------------------
    def state(self) -> dict[str, Any]:
        with self._lock:
            return {
                "algo": self.algo.state_dict(),
                "counters": {
                    "env_steps": self.trained_env_steps,
                    "episodes": self.counts["trained"],
                    "rounds": self.rounds,
                    "wall": self.wall,
                },
                "episode_index": {w: s.next_index for w, s in self.workers.items()},
                "episodes": records.saved_counts(
                    self.counts, self.rejected_by_reason, len(self._buffer)
                ),
                "schedule": self.schedule.state_dict(),
                "league": self.league.state_dict() if self.league is not None else None,
            }

    def checkpoint(self):
        """Save the run's state; its seconds go into the next row
        (``charts/checkpoint_seconds``)."""
        t0 = time.monotonic()
        path = self.run.save_checkpoint(self.state(), self.algo.version)
        self._checkpointed = time.monotonic()
        with self._lock:
            self._checkpoint_seconds = self._checkpointed - t0
        return path

    def _restore(self, state: dict[str, Any]) -> None:
        self.algo.load_state_dict(state["algo"])
        c = state["counters"]
        self.trained_env_steps = self.env_steps = c["env_steps"]
        self.counts["trained"] = c["episodes"]
        records.restore_counts(state.get("episodes"), self.counts, self.rejected_by_reason)
        self.rounds = c["rounds"]
        self._wall_before = self.wall = c["wall"]  # a checkpoint before the next round keeps it
        steps, cfg = self.trained_env_steps, self.cfg
        self.schedule = TrainSchedule.from_state(
            state.get("schedule"), steps, self.wall, cfg.steps, cfg.time_limit
        )
        self._start_league()
        if self.league is not None and state.get("league"):
            self.league.load_state_dict(state["league"])
        index = state.get("episode_index", {})
        if isinstance(index, dict):
            for worker_id, next_index in index.items():
                self.workers.setdefault(worker_id, WorkerRecord()).next_index = next_index
        self.run.truncate_metrics(self.algo.version)

    def log_evaluation(self, row: dict[str, Any], results: dict[str, Any]) -> None:
        """An evaluation against the scripted players, made by the driver off the update's
        path: it goes into the next update's row, and rates the learners and the scripted
        players in the league."""
        with self._lock:
            self._eval_row = dict(row)
            if self.league is not None:
                self.league.rate_evaluation(results)

    # -- status ---------------------------------------------------------------
    def _sps(self) -> float:
        if len(self._rate) < 2:
            return 0.0
        (t0, s0), (t1, s1) = self._rate[0], self._rate[-1]
        return (s1 - s0) / (t1 - t0) if t1 > t0 else 0.0

    def status(self) -> dict[str, Any]:
        with self._lock:
            now = time.monotonic()
            row = self.last_row
            return {
                "version": self.algo.version,
                "env_steps": self.env_steps,
                "trained_env_steps": self.trained_env_steps,
                "budget": self.cfg.steps,
                "episodes_received": self.counts["received"],
                "episodes_trained": self.counts["trained"],
                "episodes_stale": self.counts["stale"],
                "episodes_rejected": self.counts["rejected"],
                "episodes_duplicate": self.counts["duplicate"],
                "episodes_overflow": self.counts["overflow"],
                # the env steps of the episodes thrown away, played in vain
                "env_steps_stale": self.counts["stale_steps"],
                "env_steps_overflow": self.counts["overflow_steps"],
                "episodes_buffered": len(self._buffer),
                "episodes_training": self._training,
                "buffer_steps": self._buffer_steps,
                "buffer_peak_steps": self.buffer_peak_steps,
                "buffer_limit_steps": self._max_buffer_steps,
                "episodes_lost": self.counts["lost"],
                "episodes_abandoned": self.counts["abandoned"],
                "rejected_by_reason": dict(self.rejected_by_reason),
                "steps_per_second": self._sps(),
                "mean_policy_lag": sum(self.lags) / max(len(self.lags), 1),
                "workers": {
                    w: {**s.as_dict(now), **self.credits.worker_view(w, now)}
                    for w, s in self.workers.items()
                },
                "credits": self.credits.stats(now),
                "failed_workers": {w: dict(f) for w, f in self.failed_workers.items()},
                "policy_return": {
                    k.split("/")[0]: v
                    for k, v in row.items()
                    if k.endswith("/charts/episodic_return")
                },
                "policy_success": {
                    k.split("/")[0]: v for k, v in row.items() if k.endswith("/charts/success_rate")
                },
                "done": self.done,
                "run_dir": str(self.run.path),
                "target_scenes": self.target_scenes,
                "placement": records.placement_view(self.placement, self.workers),
                "removed": [dict(r) for r in self.removed],
                "ratings": self.league.ratings() if self.league is not None else {},
            }
