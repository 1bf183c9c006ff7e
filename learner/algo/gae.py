"""Generalised advantage estimation (Schulman et al. 2016), as a reversed loop.

With ``lam = 1`` the advantage is the bootstrapped Monte-Carlo return minus V,
the paper's Eq. 6.
"""

from __future__ import annotations

import numpy as np


def gae(
    rewards: np.ndarray,
    values: np.ndarray,
    last_value: float,
    terminated: bool,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Advantages and returns of one trajectory.

    rewards, values: [T]; ``last_value`` is V of the state after the last step,
    used only when the trajectory was cut (``terminated`` False). Returns
    ``(advantages [T], returns [T])`` with returns = advantages + values.
    """
    T = len(rewards)
    adv = np.zeros(T, dtype=np.float64)
    next_value = 0.0 if terminated else float(last_value)
    running = 0.0
    for t in reversed(range(T)):
        delta = rewards[t] + gamma * next_value - values[t]
        running = delta + gamma * lam * running
        adv[t] = running
        next_value = values[t]
    return adv.astype(np.float32), (adv + values).astype(np.float32)
