"""Self-play league: pools of frozen snapshots, opponent sampling and Elo ratings.

The league decides, for every training episode, who sits in each seat: the newest
("latest") weights of a learning policy, a frozen snapshot of a policy, or the
environment's scripted player. It follows two published systems:

* Unity ML-Agents' ghost trainer (``mlagents/trainers/ghost/trainer.py``): snapshots
  are saved every ``save_steps`` into a window of the ``window`` newest ones (oldest
  dropped first); a fraction ``play_against_latest_model_ratio`` of games is against the
  latest policy, the others against a snapshot drawn uniformly (``pfsp="uniform"``);
  every player has an Elo rating (``initial_elo`` 1200) and a new snapshot starts with
  the current rating of the policy it was taken from. ML-Agents swaps the opponent every
  ``swap_steps``; here the opponent is drawn once per episode.
* AlphaStar's prioritised fictitious self-play (PFSP; Vinyals et al., 2019, "Grandmaster
  level in StarCraft II using multi-agent reinforcement learning", Nature 575): a
  snapshot opponent is drawn with probability proportional to f(x), where x is the
  learner's win probability against it: f_hard(x) = (1 - x)^p favours the opponents the
  learner still loses to, f_var(x) = x (1 - x) the ones it beats half of the time.

A *side* is the policy ids that play together (``["blue-goalie", "blue-striker"]``),
seated as a whole: all latest, one snapshot version, or scripted; players are named as in
``learner.contract.players``. Pure Python and numpy: the weights it is given are opaque.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from learner.algo.ratings import elo_expected, inverse_cdf, pfsp_weights
from learner.contract.config import LeagueConfig
from learner.contract.players import (
    latest_id,
    parse_or_key_error,
    parse_player,
    scripted_id,
    snapshot_id,
)
from learner.contract.seating import Assignment

STATE_FORMAT = 1
MAX_SEATINGS = 4096  # distinct seatings whose record() work is kept (then all forgotten)


@dataclass(frozen=True)
class _Seating:
    """An assignment's players per side, the pairs of sides that play a game, and the
    PFSP record each ordered pair (learner, opponent) books its games in."""

    players: list[list[str]]
    pairs: list[tuple[int, int]]
    pfsp: dict[tuple[int, int], tuple[int, int, int]]


@dataclass(frozen=True)
class Game:
    """An episode's result, checked and ready to book (``League.game``): its seating and
    each side's score. Episodes seated and ending alike may share one."""

    seating: _Seating
    side_scores: tuple[float, ...]


# ------------------------------------------------------------------------------ assignment


# ---------------------------------------------------------------------------------- league


class League:
    """Snapshot pools, opponent draws (ML-Agents ghost trainer + AlphaStar PFSP) and Elo.

    Typical use, once per update and once per episode::

        if league.should_snapshot(version):
            league.snapshot(version, {pid: copy_of_actor_weights(pid) for pid in pids})
        a = league.draw()                 # seat a.seats, train on a.learning
        league.record(a, {"attacker": 1.0, "defender": 0.0})
    """

    def __init__(
        self,
        sides: Sequence[Sequence[str]],
        cfg: LeagueConfig,
        seed: int = 0,
        *,
        has_scripted: bool = False,
    ) -> None:
        """An empty league of ``sides`` (at least two, each policy id in one side only);
        ``seed`` seeds the generator ``draw`` uses when given none; ``has_scripted``: the env
        has a scripted player for every seat (needed for ``cfg.scripted_ratio > 0``)."""
        cfg.check()
        self.cfg = cfg
        self._sides: list[tuple[str, ...]] = [tuple(side) for side in sides]
        self._check_sides()
        if cfg.scripted_ratio > 0.0 and not has_scripted:
            raise ValueError(
                "league.scripted_ratio: > 0 needs an env with scripted players "
                "(League(..., has_scripted=True))"
            )
        self.has_scripted = has_scripted
        self._pids = [pid for side in self._sides for pid in side]
        self._rng = np.random.default_rng(seed)
        # pid -> {version: weights}, oldest first (dicts keep insertion order).
        self._pools: dict[str, dict[int, Any]] = {pid: {} for pid in self._pids}
        self._ratings: dict[str, float] = {}
        for pid in self._pids:
            self._ratings[latest_id(pid)] = float(cfg.initial_rating)
            if has_scripted:
                self._ratings[scripted_id(pid)] = float(cfg.initial_rating)
        # PFSP win record: (learning side, opponent side, version) -> [score sum, games].
        self._record: dict[tuple[int, int, int], list[float]] = {}
        self._seatings: dict[tuple, _Seating] = {}  # record()'s per-seating work, kept

    def _check_sides(self) -> None:
        if len(self._sides) < 2 or any(len(side) == 0 for side in self._sides):
            raise ValueError(f"sides: need >= 2 non-empty sides, got {self._sides}")
        pids = [pid for side in self._sides for pid in side]
        if len(set(pids)) != len(pids):
            raise ValueError(f"sides: a policy id appears twice in {self._sides}")
        for pid in pids:
            if not isinstance(pid, str) or not pid or "@" in pid or ":" in pid:
                raise ValueError(f"sides: bad policy id {pid!r} (a str without @ :)")

    @property
    def sides(self) -> list[list[str]]:
        """The sides, as given."""
        return [list(side) for side in self._sides]

    # ------------------------------------------------------------------------- snapshots

    def should_snapshot(self, version: int) -> bool:
        """Whether ``snapshot(version, ...)`` takes a snapshot, so the caller can skip
        copying weights on the other updates: ``version`` is a positive multiple of
        ``snapshot_every`` (and the league is enabled)."""
        every = self.cfg.snapshot_every
        return self.cfg.enabled and version > 0 and version % every == 0

    def snapshot(self, version: int, weights: Mapping[str, Any]) -> list[str]:
        """Freeze every policy's ``weights`` (stored as given: pass copies) when
        ``should_snapshot(version)``; the new snapshot ids, or ``[]``. A snapshot starts at
        its policy's latest rating; the oldest beyond ``pool_size`` (but the ``keep_best``
        highest-rated) are dropped with their ratings and win records."""
        if not self.should_snapshot(version):
            return []
        missing = [pid for pid in self._pids if pid not in weights]
        unknown = [pid for pid in weights if pid not in self._pools]
        if missing or unknown:
            raise KeyError(
                f"snapshot weights: missing policies {missing}, unknown policies {unknown}"
            )
        newest = self._versions(0)
        if newest and version <= newest[-1]:
            raise ValueError(
                f"snapshot version {version}: not newer than the newest snapshot v{newest[-1]}"
            )
        new_ids = []
        for pid in self._pids:
            self._pools[pid][version] = weights[pid]
            self._ratings[snapshot_id(pid, version)] = self._ratings[latest_id(pid)]
            new_ids.append(snapshot_id(pid, version))
        self._evict()
        return new_ids

    def _evict(self) -> None:
        """Drop each side's oldest snapshots beyond ``pool_size`` (ML-Agents' window), but
        never its ``keep_best`` highest-rated ones (a version's rating: the mean of its
        players' Elo; ties kept for the newer). A side's policies keep the same versions."""
        for side_index, side in enumerate(self._sides):
            versions = self._versions(side_index)
            excess = len(versions) - self.cfg.pool_size
            if excess <= 0:
                continue
            kept = set(self._best_versions(side, versions))
            for version in [v for v in versions if v not in kept][:excess]:
                for pid in side:
                    del self._pools[pid][version]
                    del self._ratings[snapshot_id(pid, version)]
                stale = [k for k in self._record if k[1:] == (side_index, version)]
                for key in stale:
                    del self._record[key]

    def _best_versions(self, side: tuple[str, ...], versions: list[int]) -> list[int]:
        """The ``keep_best`` of ``versions`` whose players' mean Elo is highest."""
        if self.cfg.keep_best <= 0:
            return []

        def rating(version: int) -> float:
            return math.fsum(self._ratings[snapshot_id(p, version)] for p in side) / len(side)

        ranked = sorted(versions, key=lambda v: (rating(v), v), reverse=True)
        return ranked[: self.cfg.keep_best]

    def _versions(self, side_index: int) -> list[int]:
        """A side's snapshot versions, oldest first (every policy of the league is
        snapshotted and evicted together, so its first policy's pool tells)."""
        return list(self._pools[self._sides[side_index][0]])

    def weights_of(self, player: str) -> Any:
        """The stored weights of snapshot ``player`` (``"attacker@v20"``); ``KeyError`` for
        anything else (unknown, evicted, a latest or a scripted player)."""
        kind, pid, version = parse_or_key_error(player)
        if kind != "snapshot":
            raise KeyError(f"{player!r}: a {kind} player; only snapshots are stored")
        if pid not in self._pools:
            raise KeyError(f"{player!r}: unknown policy {pid!r} (known: {self._pids})")
        if version not in self._pools[pid]:
            raise KeyError(
                f"{player!r}: not in the pool (evicted or never taken); pool of {pid}: "
                f"{[snapshot_id(pid, v) for v in self._pools[pid]]}"
            )
        return self._pools[pid][version]

    # ----------------------------------------------------------------------------- draws

    def draw(self, rng: np.random.Generator | None = None) -> Assignment:
        """The seats of one episode.

        With probability ``latest_ratio`` every side plays its latest policies and
        learns. Otherwise one learning side is chosen uniformly; every other side gets,
        with probability ``scripted_ratio / (1 - latest_ratio)``, the scripted players,
        and else one snapshot version for all its policies, drawn by PFSP on the
        learning side's win probability against each version. A side with no snapshot
        yet plays (and learns with) its latest policies. ``rng=None``: the league's own
        generator (seeded, saved in ``state_dict``)."""
        rng = self._rng if rng is None else rng
        if not self.cfg.enabled or rng.random() < self.cfg.latest_ratio:
            return self._all_latest()
        learner = int(rng.integers(len(self._sides)))
        non_latest = 1.0 - self.cfg.latest_ratio
        scripted_share = min(1.0, self.cfg.scripted_ratio / non_latest)
        seats = {pid: latest_id(pid) for pid in self._sides[learner]}
        learning = set(self._sides[learner])
        for side_index, side in enumerate(self._sides):
            if side_index == learner:
                continue
            versions = self._versions(side_index)
            if self.has_scripted and rng.random() < scripted_share:
                seats.update({pid: scripted_id(pid) for pid in side})
            elif versions:
                probs = pfsp_weights(
                    [self._win_prob(learner, side_index, v) for v in versions],
                    self.cfg.pfsp,
                    self.cfg.pfsp_power,
                )
                version = versions[inverse_cdf(probs, rng.random())]
                seats.update({pid: snapshot_id(pid, version) for pid in side})
            else:
                seats.update({pid: latest_id(pid) for pid in side})
                learning.update(side)
        return Assignment(
            seats={pid: seats[pid] for pid in self._pids}, learning=frozenset(learning)
        )

    def _all_latest(self) -> Assignment:
        return Assignment(
            seats={pid: latest_id(pid) for pid in self._pids},
            learning=frozenset(self._pids),
        )

    def _win_prob(self, learner: int, opponent: int, version: int) -> float:
        """x: learning side's win probability against a snapshot, with a 0.5 prior:
        (wins + draws / 2 + 1) / (games + 2)."""
        score, games = self._record.get((learner, opponent, version), (0.0, 0))
        return (score + 1.0) / (games + 2.0)

    # --------------------------------------------------------------------------- results

    def record(self, assignment: Assignment, scores: Mapping[str, float]) -> None:
        """Book an episode's result: Elo for everyone in it, the PFSP record for the
        learners. ``scores``: policy id -> 1 win, 0 loss, 0.5 draw (teammates alike). Each
        pair of opposing sides is one game scoring 0.5 + (score_A - score_B) / 2 for A; a
        side's rating is its players' mean, and each of them moves by the side's delta.
        Games against a snapshot evicted since the draw are skipped."""
        self.book(self.game(assignment, scores))

    def game(self, assignment: Assignment, scores: Mapping[str, float]) -> Game:
        """``record``'s checks and the work that depends on the result alone: ``book`` it
        (now or for every later episode seated and ending alike)."""
        seating = self._seating(assignment)
        return Game(seating, tuple(self._side_score(side, scores) for side in self._sides))

    def book(self, game: Game) -> None:
        """``record`` of a result ``game`` made: the ratings and the PFSP record."""
        seating, side_scores = game.seating, game.side_scores
        ratings = self._ratings
        rated = [all(p in ratings for p in side) for side in seating.players]
        team = [
            math.fsum(ratings[p] for p in side) / len(side) if ok else 0.0
            for side, ok in zip(seating.players, rated, strict=True)
        ]
        deltas = [0.0] * len(self._sides)
        for a, b in seating.pairs:
            if not (rated[a] and rated[b]):
                continue
            score_a = 0.5 + (side_scores[a] - side_scores[b]) / 2.0
            delta = self.cfg.elo_k * (score_a - elo_expected(team[a], team[b]))
            deltas[a] += delta
            deltas[b] -= delta
            for key, score in (
                (seating.pfsp.get((a, b)), score_a),
                (seating.pfsp.get((b, a)), 1.0 - score_a),
            ):
                if key is not None:
                    entry = self._record.setdefault(key, [0.0, 0])
                    entry[0] += score
                    entry[1] += 1
        for side, delta in zip(seating.players, deltas, strict=True):
            for player in side:
                if player in ratings:
                    ratings[player] += delta

    def _seating(self, assignment: Assignment) -> _Seating:
        """What ``record`` needs of an assignment that does not change between episodes
        seated alike: made once per seating (the few a league draws) and kept."""
        key = (tuple(assignment.seats.get(pid, "") for pid in self._pids), assignment.learning)
        seating = self._seatings.get(key)
        if seating is not None and len(assignment.seats) == len(self._pids):  # no extra seat
            return seating
        if set(assignment.seats) != set(self._pids):
            raise ValueError(
                f"assignment seats {sorted(assignment.seats)}: expected {sorted(self._pids)}"
            )
        players = [[assignment.seats[pid] for pid in side] for side in self._sides]
        for side in players:
            for player in side:
                self._is_rated(player)  # a KeyError for an id this league never issued
        pairs = [(a, b) for a in range(len(self._sides)) for b in range(a + 1, len(self._sides))]
        pfsp = {}
        for a, b in pairs:
            for learner, opponent in ((a, b), (b, a)):
                key_ = self._pfsp_key(assignment, learner, opponent)
                if key_ is not None:
                    pfsp[(learner, opponent)] = key_
        seating = _Seating(players, pairs, pfsp)
        if len(self._seatings) >= MAX_SEATINGS:
            self._seatings.clear()
        self._seatings[key] = seating
        return seating

    def _side_score(self, side: tuple[str, ...], scores: Mapping[str, float]) -> float:
        missing = [pid for pid in side if pid not in scores]
        if missing:
            raise KeyError(f"scores: missing policies {missing}")
        values = {float(scores[pid]) for pid in side}
        if len(values) != 1:
            raise ValueError(f"scores: teammates {list(side)} differ: {values}")
        value = values.pop()
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"scores: {list(side)} scored {value}, not in [0, 1]")
        return value

    def _pfsp_key(
        self, assignment: Assignment, learner: int, opponent: int
    ) -> tuple[int, int, int] | None:
        """The PFSP record a game of ``learner`` against ``opponent`` counts in: only if
        ``learner`` learned against one snapshot version (else ``None``)."""
        if not all(pid in assignment.learning for pid in self._sides[learner]):
            return None
        parsed = {parse_player(assignment.seats[pid]) for pid in self._sides[opponent]}
        kinds_versions = {(kind, version) for kind, _, version in parsed}
        if len(kinds_versions) != 1:
            return None
        kind, version = kinds_versions.pop()
        if kind != "snapshot" or version is None:
            return None
        return (learner, opponent, version)

    def _is_rated(self, player: str) -> bool:
        """True if ``player`` has a rating; False for a snapshot evicted since its draw.

        Raises:
            KeyError: an id the league never issued.
        """
        if player in self._ratings:
            return True
        kind, pid, _ = parse_or_key_error(player)
        if kind == "snapshot" and pid in self._pools:
            return False
        raise KeyError(f"player {player!r}: not in this league")

    def rate_match(self, player_a: str, player_b: str, score_a: float) -> tuple[float, float]:
        """Elo update for one game outside training (e.g. ``"attacker@latest"`` against
        ``"scripted:defender"``, score 1 / 0.5 / 0 for A); the two new ratings. A scripted
        player not yet rated starts at ``initial_rating``."""
        if not 0.0 <= score_a <= 1.0:
            raise ValueError(f"score_a: expected 1, 0.5 or 0, got {score_a}")
        self.rate_series(player_a, player_b, score_a, 1)
        return self._ratings[player_a], self._ratings[player_b]

    def rate_series(self, player_a: str, player_b: str, score_a: float, games: int) -> None:
        """Elo update for ``games`` games of A against B in which A scored ``score_a``
        (wins + draws / 2), from the ratings before the series (one update of
        K * (score - games * expected), the usual rating of a tournament)."""
        if games <= 0:
            return
        for player in (player_a, player_b):
            kind, pid, _ = parse_or_key_error(player)
            if kind == "scripted" and pid in self._pools:
                self._ratings.setdefault(player, float(self.cfg.initial_rating))
            if player not in self._ratings:
                raise KeyError(f"player {player!r}: not in this league (or evicted)")
        r_a, r_b = self._ratings[player_a], self._ratings[player_b]
        delta = self.cfg.elo_k * (score_a - games * elo_expected(r_a, r_b))
        self._ratings[player_a], self._ratings[player_b] = r_a + delta, r_b - delta

    # --------------------------------------------------------------------------- reports

    def ratings(self) -> dict[str, float]:
        """Player id -> Elo rating, for latest, pooled snapshot and scripted players."""
        return dict(self._ratings)

    def pool(self) -> dict[str, list[str]]:
        """Policy id -> its pooled snapshot player ids, oldest first."""
        return {p: [snapshot_id(p, v) for v in vs] for p, vs in self._pools.items()}

    def stats(self) -> dict[str, float]:
        """Flat numbers for a metrics row.

        Keys: ``league/<player>/elo`` for every rated player, ``league/<pid>/pool_size``,
        and, once the policy's side has learned against its current pool,
        ``league/<pid>/games_vs_pool`` and ``league/<pid>/win_rate_vs_pool`` (mean
        score, draws counting 1/2, no prior).
        """
        out = {f"league/{p}/elo": r for p, r in self._ratings.items()}
        for side_index, side in enumerate(self._sides):
            score = games = 0.0
            for (learner, _, _), (s, g) in self._record.items():
                if learner == side_index:
                    score, games = score + s, games + g
            for pid in side:
                out[f"league/{pid}/pool_size"] = float(len(self._pools[pid]))
                if games > 0:
                    out[f"league/{pid}/games_vs_pool"] = float(games)
                    out[f"league/{pid}/win_rate_vs_pool"] = score / games
        return out

    # ------------------------------------------------------------------------ checkpoint

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume: pools with weights, ratings, win records and the
        generator state. Plain dicts, lists, tuples, str, int and float (plus the weights
        as given), fit for pickle or ``torch.save``. The config is not part of it."""
        pools = {p: [[v, w] for v, w in vs.items()] for p, vs in self._pools.items()}
        return {
            "format": STATE_FORMAT,
            "sides": self.sides,
            "pools": pools,
            "ratings": dict(self._ratings),
            "record": [[*k, float(s), int(g)] for k, (s, g) in self._record.items()],
            "rng": self._rng.bit_generator.state,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore ``state_dict()``; the league keeps its own config, and a pool larger
        than ``pool_size`` is trimmed as ``snapshot`` trims it.

        Raises:
            ValueError: another format, or other sides than this league's.
        """
        if state.get("format") != STATE_FORMAT:
            raise ValueError(f"league state: format {state.get('format')!r}, not 1")
        if [list(side) for side in state["sides"]] != self.sides:
            raise ValueError(f"league state: sides {state['sides']} != {self.sides}")
        pools = state["pools"]
        self._pools = {p: {int(v): w for v, w in pools[p]} for p in self._pids}
        self._ratings = {str(p): float(r) for p, r in state["ratings"].items()}
        self._record = {
            (int(lrn), int(opp), int(v)): [float(s), int(g)]
            for lrn, opp, v, s, g in state["record"]
        }
        self._rng.bit_generator.state = state["rng"]
        self._evict()
