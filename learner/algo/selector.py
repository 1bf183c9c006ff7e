"""The effective-trajectory selector (paper Sec. 4.3, after the authors' MDPPO code).

After a round of complete episodes from all scenes, every agent trajectory is
labelled:

- *complete*: its agent achieved its goal (``success`` at its last step);
- *auxiliary*: not complete, but its return is at or above the threshold of
  its kind, the smallest return among the top ``aux_top_fraction`` (40 %) of
  that kind's returns in the round;
- *plain*: neither.

Complete and auxiliary trajectories are *effective*. Each policy trains on its
own trajectories (all of them, or with ``own="effective"`` only the effective
ones) and borrows the effective trajectories of other policies of the same
kind (same spaces, same reward meaning): complete ones first, then auxiliary,
higher returns first, whole trajectories only, until the borrowed steps would
exceed ``share_ratio`` times its own step count. Borrowed steps keep their
behaviour log-probs; the learner drops those its own policy finds less likely
than ``min_prob`` (``ratio`` mode), and counts them.

With the self-play league, the frozen snapshots of a kind are donors too: an episode a
snapshot attacker won is an effective trajectory of kind attacker that the learning
attacker may borrow. So with one policy per kind MPO's sharing still has someone to
borrow from (the paper's M scenes' best trajectories, across time as well as scenes).
Two options narrow the donors: ``donors="concurrent"`` borrows from the policies playing
now only, never from a snapshot (the paper's "policies at time t"); ``max_donor_age``
borrows only from donors at most that many weights versions behind the learner
(``donor_age``; the trajectories it leaves out are counted, ``too_old_trajs``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from learner.contract.config import SelectorConfig
from learner.contract.episode import AgentTrajectory, Episode

COMPLETE, AUXILIARY, PLAIN = "complete", "auxiliary", "plain"


@dataclass
class Selected:
    """One trajectory chosen to train one policy."""

    episode: Episode
    agent: str
    label: str  # complete, auxiliary or plain
    borrowed: bool  # it comes from another policy

    @property
    def trajectory(self) -> AgentTrajectory:
        return self.episode.trajectories[self.agent]


@dataclass
class SelectionCounts:
    """Per policy and round: what the selector chose (trajectories and steps)."""

    own_trajs: int = 0
    own_steps: int = 0
    own_complete: int = 0
    own_auxiliary: int = 0
    own_skipped: int = 0  # own plain trajectories left out (own="effective")
    borrowed_trajs: int = 0
    borrowed_steps: int = 0
    borrowed_complete: int = 0
    borrowed_auxiliary: int = 0
    capped_trajs: int = 0  # effective trajectories of others that did not fit under the cap
    too_old_trajs: int = 0  # effective trajectories of donors older than max_donor_age
    dropped_steps: int = 0  # borrowed steps dropped by the low-probability filter (learner)
    threshold: float = field(default=math.inf)  # the auxiliary return threshold of the kind
    # how many weights versions older than the learner's the borrowed steps' donors are
    # (``donor_age``), over the borrowed steps; nan without borrowed steps or a version
    donor_age_mean: float = math.nan
    donor_age_max: float = math.nan

    def as_dict(self) -> dict[str, float]:
        return dict(self.__dict__)


def weights_version(traj: AgentTrajectory) -> int:
    """The weights version that acted ``traj``: a league snapshot's ``"<pid>@v<n>"`` is n
    (the weights after update n; its trajectories carry the runner's newest version),
    any other player the version it was acted with."""
    _, sep, tag = traj.policy_id.rpartition("@")
    if sep and tag.startswith("v") and tag[1:].isdigit():
        return int(tag[1:])
    return traj.version


def donor_age(traj: AgentTrajectory, version: int) -> int:
    """How many weights versions older than a learner at ``version`` ``traj``'s actor is."""
    return version - weights_version(traj)


def aux_threshold(returns: list[float], top_fraction: float) -> float:
    """The smallest return among the top ``top_fraction`` of ``returns``.

    >>> aux_threshold([5.0, 1.0, 3.0, 2.0, 4.0], 0.4)  # top 40 % of 5 = 2: {5, 4}
    4.0
    """
    k = math.ceil(top_fraction * len(returns))
    if k == 0:
        return math.inf
    return sorted(returns, reverse=True)[k - 1]


def label_round(
    episodes: list[Episode], kinds: dict[str, str], top_fraction: float
) -> tuple[list[tuple[Episode, str, str]], dict[str, float]]:
    """Label every agent trajectory of the round; returns ``[(episode, agent, label)]``
    and the auxiliary threshold per kind."""
    returns: dict[str, list[float]] = {}
    for ep in episodes:
        for traj in ep.trajectories.values():
            if traj.policy_id not in kinds:  # a scripted opponent: nobody trains on it
                continue
            returns.setdefault(kinds[traj.policy_id], []).append(traj.episode_return)
    thresholds = {kind: aux_threshold(r, top_fraction) for kind, r in returns.items()}
    labelled = []
    for ep in episodes:
        for agent, traj in ep.trajectories.items():
            if traj.policy_id not in kinds:
                continue
            if traj.succeeded:
                label = COMPLETE
            elif traj.episode_return >= thresholds[kinds[traj.policy_id]]:
                label = AUXILIARY
            else:
                label = PLAIN
            labelled.append((ep, agent, label))
    return labelled, thresholds


def select(
    episodes: list[Episode],
    kinds: dict[str, str],
    cfg: SelectorConfig,
    donors: dict[str, str] | None = None,
    version: int | None = None,
) -> tuple[dict[str, list[Selected]], dict[str, SelectionCounts]]:
    """Choose, for every policy in ``kinds`` (policy id -> kind), the trajectories
    it trains on this round, and count the choice. ``donors`` (player id -> kind) are
    frozen players of the round, the league's snapshots: nobody trains them, but their
    effective trajectories are borrowed like those of any other policy of their kind
    (with ``cfg.donors == "concurrent"`` they are not; their returns still count towards
    the auxiliary threshold). ``version``: the learners' weights version; the donors'
    age is counted against it, and ``cfg.max_donor_age`` needs it."""
    if cfg.enabled and cfg.max_donor_age and version is None:
        raise ValueError("selector.max_donor_age: select() needs the learners' version")
    donors = donors or {}
    labelled, thresholds = label_round(episodes, {**kinds, **donors}, cfg.aux_top_fraction)
    chosen: dict[str, list[Selected]] = {pid: [] for pid in kinds}
    counts = {
        pid: SelectionCounts(threshold=thresholds.get(k, math.inf)) for pid, k in kinds.items()
    }
    for ep, agent, label in labelled:
        pid = ep.trajectories[agent].policy_id
        if pid not in counts:  # a donor's trajectory: only ever borrowed
            continue
        n = counts[pid]
        if cfg.enabled and cfg.own == "effective" and label == PLAIN:
            n.own_skipped += 1
            continue
        chosen[pid].append(Selected(ep, agent, label, borrowed=False))
        n.own_trajs += 1
        n.own_steps += len(ep.trajectories[agent])
        n.own_complete += label == COMPLETE
        n.own_auxiliary += label == AUXILIARY
    if not cfg.enabled:
        return chosen, counts

    effective = [(ep, agent, label) for ep, agent, label in labelled if label != PLAIN]
    # complete first, then auxiliary; higher returns first; stable otherwise
    effective.sort(key=lambda e: (e[2] != COMPLETE, -e[0].trajectories[e[1]].episode_return))
    for pid, kind in kinds.items():
        n = counts[pid]
        cap = math.floor(cfg.share_ratio * n.own_steps)
        for ep, agent, label in effective:
            traj = ep.trajectories[agent]
            if (
                traj.policy_id == pid
                or kinds.get(traj.policy_id, donors.get(traj.policy_id)) != kind
            ):
                continue
            if cfg.donors == "concurrent" and traj.policy_id not in kinds:  # a snapshot
                continue
            if cfg.max_donor_age and donor_age(traj, version) > cfg.max_donor_age:
                n.too_old_trajs += 1
                continue
            if n.borrowed_steps + len(traj) > cap:
                n.capped_trajs += 1
                continue
            chosen[pid].append(Selected(ep, agent, label, borrowed=True))
            n.borrowed_trajs += 1
            n.borrowed_steps += len(traj)
            n.borrowed_complete += label == COMPLETE
            n.borrowed_auxiliary += label == AUXILIARY
    if version is not None:
        for pid, items in chosen.items():
            borrowed = [s.trajectory for s in items if s.borrowed]
            ages = [(donor_age(t, version), len(t)) for t in borrowed]
            steps = sum(t for _, t in ages)
            if steps:
                counts[pid].donor_age_mean = sum(a * t for a, t in ages) / steps
                counts[pid].donor_age_max = float(max(a for a, _ in ages))
    return chosen, counts


def can_borrow(kinds: dict[str, str], snapshots: bool, cfg: SelectorConfig) -> bool:
    """Whether any policy of ``kinds`` (policy id -> kind) ever has a donor: another
    policy of its kind, or, where ``snapshots`` (the run's league seats frozen
    snapshots) and ``cfg.donors`` takes them, a snapshot of its own kind. Without one
    the selector borrows nothing and each policy trains on its own trajectories alone."""
    if not cfg.enabled:
        return False
    if len(set(kinds.values())) < len(kinds):  # two policies share a kind
        return True
    return snapshots and cfg.donors != "concurrent"


def snapshot_donors(episodes: list[Episode], kinds: dict[str, str]) -> dict[str, str]:
    """The league snapshots that played in the round (``"<pid>@v<n>"`` of a policy in
    ``kinds``), each with its policy's kind: ``select``'s donors."""
    donors = {}
    for ep in episodes:
        for traj in ep.trajectories.values():
            pid, sep, _ = traj.policy_id.rpartition("@")
            if sep and pid in kinds:
                donors[traj.policy_id] = kinds[pid]
    return donors


def own_effective_weights(
    items: list[Selected], weights: list[np.ndarray], own_weight: float
) -> list[np.ndarray]:
    """``weights`` (one array per item, its steps' surrogate weights) with the own
    effective steps (complete or auxiliary) weighing ``own_weight`` times the own plain
    ones, the own steps scaled to a mean weight of 1; borrowed items' weights unchanged
    (``selector.own_weight``)."""
    factors = {
        i: 1.0 if item.label == PLAIN else own_weight
        for i, item in enumerate(items)
        if not item.borrowed
    }
    steps = sum(len(weights[i]) for i in factors)
    mass = sum(f * len(weights[i]) for i, f in factors.items())
    out = list(weights)
    for i, f in factors.items():
        out[i] = (weights[i] * (f * steps / mass)).astype(np.float32)
    return out
