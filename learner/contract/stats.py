"""Statistics of a round of episodes, per policy: what the curves plot."""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from learner.contract.episode import Episode

SCRIPTED = "scripted"  # the policy id of agents played by a scripted opponent


def is_frozen(policy_id: str) -> bool:
    """A player nobody trains: a scripted opponent or a league snapshot (``pid@v<n>``)."""
    return policy_id == SCRIPTED or "@" in policy_id


def round_stats(episodes: list[Episode]) -> dict[str, float]:
    """``<policy>/charts/episodic_return``, ``.../success_rate``, ``.../episodes`` and
    ``.../episode_length`` over the round's trajectories of each learned policy,
    ``.../success_rate_vs_scripted`` over its episodes against a scripted opponent and
    ``.../success_rate_vs_snapshots`` over those against the league's snapshots."""
    returns: dict[str, list[float]] = defaultdict(list)
    wins: dict[str, list[bool]] = defaultdict(list)
    lengths: dict[str, list[int]] = defaultdict(list)
    vs_scripted: dict[str, list[bool]] = defaultdict(list)
    vs_snapshots: dict[str, list[bool]] = defaultdict(list)
    scripted_episodes = 0
    for ep in episodes:
        with_scripted = any(t.policy_id == SCRIPTED for t in ep.trajectories.values())
        with_snapshot = any("@" in t.policy_id for t in ep.trajectories.values())
        scripted_episodes += with_scripted
        for traj in ep.trajectories.values():
            if is_frozen(traj.policy_id):
                continue
            returns[traj.policy_id].append(traj.episode_return)
            wins[traj.policy_id].append(traj.succeeded)
            lengths[traj.policy_id].append(len(traj))
            if with_scripted:
                vs_scripted[traj.policy_id].append(traj.succeeded)
            if with_snapshot:
                vs_snapshots[traj.policy_id].append(traj.succeeded)
    out: dict[str, float] = {}
    for pid in returns:
        out[f"{pid}/charts/episodic_return"] = float(np.mean(returns[pid]))
        out[f"{pid}/charts/success_rate"] = float(np.mean(wins[pid]))
        out[f"{pid}/charts/episode_length"] = float(np.mean(lengths[pid]))
        out[f"{pid}/charts/episodes"] = float(len(returns[pid]))
        if vs_scripted[pid]:
            out[f"{pid}/charts/success_rate_vs_scripted"] = float(np.mean(vs_scripted[pid]))
        if vs_snapshots[pid]:
            out[f"{pid}/charts/success_rate_vs_snapshots"] = float(np.mean(vs_snapshots[pid]))
    if scripted_episodes:
        out["charts/scripted_episodes"] = float(scripted_episodes)
    return out
