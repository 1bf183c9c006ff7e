"""An episode's seats (policy id -> player, from the league) as a scene plays them: which
agents the env's scripted players take and which a frozen snapshot's weights, and, back
from a finished episode, the seats it was played with (its trajectories' policy ids)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from learner.contract.episode import Episode
from learner.contract.inference import ActorWeights
from learner.contract.mapping import PolicyMapping
from learner.contract.players import latest_id, parse_player, scripted_id
from learner.contract.stats import SCRIPTED


@dataclass(frozen=True)
class Assignment:
    """Who plays in one episode.

    Attributes:
        seats: policy id -> player id seated in that policy's place for the episode.
        learning: the policy ids whose trajectories are trained on; exactly the seats
            that hold a latest player.
    """

    seats: dict[str, str]
    learning: frozenset[str]

    def opponents(self) -> dict[str, str]:
        """The seats that do not learn: policy id -> snapshot or scripted player id."""
        return {pid: p for pid, p in self.seats.items() if pid not in self.learning}

    @property
    def kind(self) -> str:
        """``"latest"`` (all latest), ``"snapshot"``, ``"scripted"``, or ``"mixed"``.

        ``"mixed"`` only occurs with three or more sides (snapshots and scripted).
        """
        kinds = {parse_player(p)[0] for p in self.opponents().values()}
        if not kinds:
            return "latest"
        return kinds.pop() if len(kinds) == 1 else "mixed"


class Seating:
    """``SceneRunner.run_episode``'s keyword arguments for the seats of one episode."""

    def __init__(
        self,
        agents: list[str],
        mapping: PolicyMapping,
        scripted_factory: Callable[[str], Callable] | None = None,
    ):
        self.agents = list(agents)
        self.mapping = mapping
        self._scripted_factory = scripted_factory
        self._scripted: dict[str, Callable] = {}

    def kwargs(
        self, seats: Mapping[str, str], scene_id: int, snapshots: Mapping[str, ActorWeights]
    ) -> dict[str, Any]:
        """``{"scripted": {agent: player}, "frozen": {agent: (player id, weights)}}``.
        ``KeyError`` for a snapshot missing from ``snapshots`` or a scripted seat without
        a scripted factory."""
        scripted: dict[str, Callable] = {}
        frozen: dict[str, tuple[str, ActorWeights]] = {}
        for agent in self.agents:
            player = seats.get(self.mapping.policy_for(agent, scene_id))
            if player is None:
                continue
            kind, _, _ = parse_player(player)
            if kind == "scripted":
                if self._scripted_factory is None:
                    raise KeyError(f"seat {player!r}: this scene has no scripted players")
                if agent not in self._scripted:
                    self._scripted[agent] = self._scripted_factory(agent)
                scripted[agent] = self._scripted[agent]
            elif kind == "snapshot":
                frozen[agent] = (player, snapshots[player])
        return {"scripted": scripted, "frozen": frozen}


def seats_played(episode: Episode, mapping: PolicyMapping) -> dict[str, str]:
    """The seats ``episode`` was played with, from its trajectories: policy id -> player
    (a snapshot's id as recorded, ``scripted:<pid>`` for a scripted agent, else latest)."""
    seats = {}
    for agent, traj in episode.trajectories.items():
        pid = mapping.policy_for(agent, episode.scene_id)
        if traj.policy_id == SCRIPTED:
            seats[pid] = scripted_id(pid)
        elif traj.policy_id == pid:
            seats[pid] = latest_id(pid)
        else:
            seats[pid] = traj.policy_id
    return seats
