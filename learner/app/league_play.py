"""The self-play league at work in a run: who plays each episode's seats, the results it
books, the snapshots it takes after updates (``learner/algo/league.py`` holds the math).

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

from learner.algo.league import Assignment, League
from learner.algo.ratings import parse_player
from learner.contract.config import ConfigError, TrainConfig
from learner.contract.episode import Episode
from learner.contract.inference import ActorWeights
from learner.contract.mapping import PolicyMapping, agent_team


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


class LeaguePlay:
    """The leagues of a run, and what the trainer asks of them per episode and update."""

    def __init__(
        self,
        cfg: TrainConfig,
        env,
        mapping: PolicyMapping,
        scripted_factory: Callable[[str], Callable] | None,
    ):
        self.mapping = mapping
        self.agents = list(env.possible_agents)
        self.leagues: list[League] = []
        members = mapping.population
        for member in range(members):
            sides = scene_sides(env, mapping, member)
            if sides is None:
                self.leagues = []
                break
            seed = int(np.random.SeedSequence([cfg.seed, 7, member]).generate_state(1)[0])
            has_scripted = scripted_factory is not None
            self.leagues.append(League(sides, cfg.league, seed, has_scripted=has_scripted))
        self._scripted_factory = scripted_factory
        self._scripted: dict[str, Callable] = {}

    @property
    def active(self) -> bool:
        return bool(self.leagues)

    def league_of(self, scene_id: int) -> League:
        return self.leagues[scene_id % len(self.leagues)]

    def draw(self, scene_id: int) -> Assignment:
        return self.league_of(scene_id).draw()

    def seating(self, scene_id: int, assignment: Assignment) -> dict[str, Any]:
        """``SceneRunner.run_episode``'s keyword arguments for ``assignment``: scripted
        players and frozen snapshots in the seats that do not learn."""
        league = self.league_of(scene_id)
        scripted: dict[str, Callable] = {}
        frozen: dict[str, tuple[str, ActorWeights]] = {}
        for agent in self.agents:
            player = assignment.seats[self.mapping.policy_for(agent, scene_id)]
            kind, _, _ = parse_player(player)
            if kind == "scripted":
                if agent not in self._scripted:
                    self._scripted[agent] = self._scripted_factory(agent)
                scripted[agent] = self._scripted[agent]
            elif kind == "snapshot":
                frozen[agent] = (player, league.weights_of(player))
        return {"scripted": scripted, "frozen": frozen}

    def record(self, episode: Episode, assignment: Assignment) -> None:
        """Book the episode's result: a side scores 1 if one of its agents succeeded."""
        league = self.league_of(episode.scene_id)
        scores = {}
        for side in league.sides:
            won = any(
                episode.trajectories[a].succeeded
                for a in self.agents
                if self.mapping.policy_for(a, episode.scene_id) in side
            )
            scores.update({pid: float(won) for pid in side})
        league.record(assignment, scores)

    def after_update(self, version: int, weights: dict[str, ActorWeights]) -> None:
        """Snapshot every member's policies when the league's cadence says so."""
        for league in self.leagues:
            if league.should_snapshot(version):
                mine = {pid: weights[pid] for side in league.sides for pid in side}
                league.snapshot(version, mine)

    def rate_evaluation(self, results: dict[str, dict[str, Any]]) -> None:
        """Elo of each learned policy against the scripted players from an evaluation
        (``evaluate``'s results: agent -> successes of that agent, learned, against the
        scripted others); the scripted players' ratings are the fixed point of the curve."""
        for agent, r in results.items():
            pid = self.mapping.policy_for(agent, 0)
            league = self.leagues[0]
            side = next(s for s in league.sides if pid in s)
            for other in league.sides:
                if other is not side:
                    for opp in other:
                        league.rate_series(
                            f"{pid}@latest", f"scripted:{opp}", r["successes"], r["episodes"]
                        )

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


def make_league(cfg: TrainConfig, mapping: PolicyMapping) -> LeaguePlay | None:
    """The run's league, or None: off in the config, maddpg, or no two sides to set apart."""
    if not cfg.league.enabled or cfg.algo == "maddpg":
        return None
    import functools

    import envs
    from learner.eval.evaluate import has_scripted

    env = envs.make(cfg.env, **cfg.env_config)
    try:
        scripted = has_scripted(cfg.env, list(env.possible_agents))
        factory = functools.partial(envs.scripted, cfg.env) if scripted else None
        if cfg.league.scripted_ratio > 0 and factory is None:
            raise ConfigError(f"league.scripted_ratio: env {cfg.env!r} has no scripted players")
        play = LeaguePlay(cfg, env, mapping, factory)
    finally:
        env.close()
    return play if play.active else None
