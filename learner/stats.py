"""Statistics of a round of episodes, per policy: what the curves plot."""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from learner.episode import Episode


def round_stats(episodes: list[Episode]) -> dict[str, float]:
    """``<policy>/charts/episodic_return``, ``.../success_rate``, ``.../episodes`` and
    ``.../episode_length`` over the round's trajectories of each policy."""
    returns: dict[str, list[float]] = defaultdict(list)
    wins: dict[str, list[bool]] = defaultdict(list)
    lengths: dict[str, list[int]] = defaultdict(list)
    for ep in episodes:
        for traj in ep.trajectories.values():
            returns[traj.policy_id].append(traj.episode_return)
            wins[traj.policy_id].append(traj.succeeded)
            lengths[traj.policy_id].append(len(traj))
    out: dict[str, float] = {}
    for pid in returns:
        out[f"{pid}/charts/episodic_return"] = float(np.mean(returns[pid]))
        out[f"{pid}/charts/success_rate"] = float(np.mean(wins[pid]))
        out[f"{pid}/charts/episode_length"] = float(np.mean(lengths[pid]))
        out[f"{pid}/charts/episodes"] = float(len(returns[pid]))
    return out
