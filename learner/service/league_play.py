"""The self-play league at work in a run, serial or distributed: the seats of each
episode, the results it books, the snapshots it takes after updates
(``learner/algo/league.py`` holds the math, ``learner/contract/seating.py`` how a scene
plays the seats).

One ``League`` per population member: scene ``s`` is played by member ``s % population``
of every policy, so its sides are that member's policies. A side is a team (soccer's
blue goalie and striker) or, in an env without teams, one agent's policy (the USV's
attacker, the defender). Where two sides would share a policy (one policy for both
walkers of a symmetric game) there is nothing to freeze apart, and the league is off.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

import envs
from learner.algo.league import Game, League
from learner.contract.config import ConfigError, TrainConfig
from learner.contract.episode import Episode
from learner.contract.inference import ActorWeights
from learner.contract.mapping import PolicyMapping, agent_team
from learner.contract.players import latest_id
from learner.contract.problem import scripted_factory
from learner.contract.seating import Assignment, Seating, seats_played

MAX_GAMES = 4096  # distinct (seats, results) whose checked game is kept


def scene_sides(env, mapping: PolicyMapping, scene_id: int) -> list[list[str]] | None:
    """The sides of scene ``scene_id`` (policy ids that play together), or None when two
    sides would share a policy or the scene has a single side."""
    groups: dict[str, list[str]] = {}
    for agent in env.possible_agents:
        team = agent_team(env, agent) or agent
        pid = mapping.policy_for(agent, scene_id)
        if pid not in groups.setdefault(team, []):
            groups[team].append(pid)
    sides = list(groups.values())
    pids = [pid for side in sides for pid in side]
    if len(sides) < 2 or len(set(pids)) != len(pids):
        return None
    return sides


def league_never_seats(cfg: TrainConfig, mapping: PolicyMapping) -> str | None:
    """Why the league, on in ``cfg``, would never seat a snapshot or a scripted player
    apart from the newest policies (``scene_sides`` finds no two sides to set apart), or
    None: it does, or it is off in the config (or maddpg's)."""
    if not _league_on(cfg):
        return None
    env = envs.make(cfg.env, **cfg.env_config)
    try:
        if all(scene_sides(env, mapping, m) is not None for m in range(mapping.population)):
            return None
        teams = {agent_team(env, a) or a for a in env.possible_agents}
    finally:
        env.close()
    if len(teams) < 2:
        return f"env {cfg.env!r} has a single side"
    return (
        f"the sides play the same policies (policy_mapping: {mapping.mode}), so none can "
        "be frozen apart (policy_mapping: team_kind gives each team its own)"
    )


class LeaguePlay:
    """The leagues of a run, and what the drivers ask of them per episode and update."""

    def __init__(self, cfg: TrainConfig, env, mapping: PolicyMapping, factory=None):
        self.mapping = mapping
        self.leagues: list[League] = []
        for member in range(mapping.population):
            sides = scene_sides(env, mapping, member)
            if sides is None:
                self.leagues = []
                break
            seed = int(np.random.SeedSequence([cfg.seed, 7, member]).generate_state(1)[0])
            league = League(sides, cfg.league, seed, has_scripted=factory is not None)
            self.leagues.append(league)
        self.seating = Seating(list(env.possible_agents), mapping, factory)
        self._games: dict[tuple, Game] = {}  # record()'s checked results, kept

    @property
    def active(self) -> bool:
        return bool(self.leagues)

    def league_of(self, scene_id: int) -> League:
        return self.leagues[scene_id % len(self.leagues)]

    def episode_kwargs(self, scene_id: int) -> dict[str, Any]:
        """Draw the seats of scene ``scene_id``'s next episode: ``run_episode``'s kwargs."""
        league = self.league_of(scene_id)
        seats = league.draw().seats
        snapshots = {p: league.weights_of(p) for p in seats.values() if "@v" in p}
        return self.seating.kwargs(seats, scene_id, snapshots)

    def plan(self, size: int) -> tuple[list[dict[str, str]], dict[str, ActorWeights]]:
        """``size`` episodes' seats for scene workers (every member's seats in each), and
        the snapshot weights they name."""
        plan, snapshots = [], {}
        for _ in range(size):
            seats: dict[str, str] = {}
            for league in self.leagues:
                seats.update(league.draw().seats)
            plan.append(seats)
            for league in self.leagues:
                for player in seats.values():
                    if "@v" in player and player.split("@")[0] in league.pool():
                        snapshots[player] = league.weights_of(player)
        return plan, snapshots

    def record(self, episode: Episode) -> None:
        """Book the result of an episode played with league seats (its trajectories say
        which): a side scores 1 if one of its agents succeeded."""
        member = episode.scene_id % len(self.leagues)
        trajectories = episode.trajectories.items()
        key = (  # all the result depends on: episodes alike share their seats and scores
            member,
            tuple((agent, t.policy_id, t.succeeded) for agent, t in trajectories),
        )
        league = self.leagues[member]
        game = self._games.get(key)
        if game is None:
            game = league.game(*self._result(episode))
            if len(self._games) >= MAX_GAMES:
                self._games.clear()
            self._games[key] = game
        league.book(game)

    def _result(self, episode: Episode) -> tuple[Assignment, dict[str, float]]:
        league = self.league_of(episode.scene_id)
        seats = seats_played(episode, self.mapping)
        learning = frozenset(pid for pid, p in seats.items() if p == latest_id(pid))
        winners = {  # the policies of the agents that succeeded
            self.mapping.policy_for(agent, episode.scene_id)
            for agent, traj in episode.trajectories.items()
            if traj.succeeded
        }
        scores = {pid: float(not winners.isdisjoint(side)) for side in league.sides for pid in side}
        return Assignment(seats=seats, learning=learning), scores

    def after_update(self, version: int, weights: Callable[[], dict[str, ActorWeights]]) -> None:
        """Snapshot every member's policies when the league's cadence says so (``weights``
        exports the newest actors; called only then)."""
        due = [league for league in self.leagues if league.should_snapshot(version)]
        exported = weights() if due else {}
        for league in due:
            league.snapshot(version, {pid: exported[pid] for side in league.sides for pid in side})

    def rate_evaluation(self, results: dict[str, dict[str, Any]]) -> None:
        """Elo of each learned policy against the scripted players from an evaluation
        (``evaluate``'s results: agent -> successes of that agent, learned, against the
        scripted others); the scripted players' ratings are the fixed point of the curve."""
        league = self.leagues[0]
        for agent, r in results.items():
            pid = self.mapping.policy_for(agent, 0)
            for side in league.sides:
                if pid in side:
                    continue
                for opp in side:
                    league.rate_series(
                        latest_id(pid), f"scripted:{opp}", r["successes"], r["episodes"]
                    )

    def ratings(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for league in self.leagues:
            out.update(league.ratings())
        return out

    def stats(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for league in self.leagues:
            out.update(league.stats())
        return out

    def state_dict(self) -> list[dict[str, Any]]:
        return [league.state_dict() for league in self.leagues]

    def load_state_dict(self, state: list[dict[str, Any]]) -> None:
        for league, s in zip(self.leagues, state, strict=True):
            league.load_state_dict(s)


def _league_on(cfg: TrainConfig) -> bool:
    return cfg.league.enabled and cfg.algo != "maddpg"


def league_waits(cfg: TrainConfig, env_steps: int) -> bool:
    """Whether the run's league is on but has not started at ``env_steps`` trained
    (``league.start_env_steps``): ``make_league`` is then asked again later."""
    return _league_on(cfg) and env_steps < cfg.league.start_env_steps


def make_league(cfg: TrainConfig, mapping: PolicyMapping, env_steps: int = 0) -> LeaguePlay | None:
    """The run's league at ``env_steps`` trained, or None: off in the config, maddpg, not
    started yet (``league_waits``), or no two sides to set apart."""
    if not _league_on(cfg) or env_steps < cfg.league.start_env_steps:
        return None
    factory = scripted_factory(cfg)
    if cfg.league.scripted_ratio > 0 and factory is None:
        raise ConfigError(f"league.scripted_ratio: env {cfg.env!r} has no scripted players")
    env = envs.make(cfg.env, **cfg.env_config)
    try:
        play = LeaguePlay(cfg, env, mapping, factory)
    finally:
        env.close()
    return play if play.active else None
