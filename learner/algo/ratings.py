"""The numbers of a self-play league: Elo ratings (as in ML-Agents' GhostController),
AlphaStar's prioritised fictitious self-play weights, and the ids of players.

Players are named by ``learner.contract.players``. Plain Python and numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from learner.contract.config import PFSP_MODES


def elo_expected(r_a: float, r_b: float) -> float:
    """Expected score of a player rated ``r_a`` against one rated ``r_b`` (standard Elo).

    Args:
        r_a: rating of player A.
        r_b: rating of player B.

    Returns:
        1 / (1 + 10^((r_b - r_a) / 400)), between 0 and 1.
    """
    return 1.0 / (1.0 + 10.0 ** ((r_b - r_a) / 400.0))


def elo_update(r_a: float, r_b: float, score_a: float, k: float) -> tuple[float, float]:
    """Both ratings after one game (standard Elo, as in ML-Agents' GhostController).

    Args:
        r_a: rating of player A before the game.
        r_b: rating of player B before the game.
        score_a: A's result: 1 win, 0.5 draw, 0 loss (B scored ``1 - score_a``).
        k: the K-factor, the most a rating can move in one game.

    Returns:
        ``(r_a + d, r_b - d)`` with d = k * (score_a - elo_expected(r_a, r_b)).
    """
    delta = k * (score_a - elo_expected(r_a, r_b))
    return r_a + delta, r_b - delta


def pfsp_weights(
    win_probs: Sequence[float] | np.ndarray, mode: str = "hard", power: float = 2.0
) -> np.ndarray:
    """Sampling probabilities of candidate opponents (AlphaStar's PFSP).

    Args:
        win_probs: x_i, the learner's probability of beating candidate i, each in [0, 1].
        mode: ``"hard"``: f(x) = (1 - x)^power; ``"variance"``: f(x) = x (1 - x);
            ``"uniform"``: f(x) = 1 (plain fictitious self-play).
        power: the exponent p of ``"hard"``; larger p focuses harder on the opponents
            the learner loses to.

    Returns:
        f(x_i) / sum_j f(x_j); uniform where every f(x_i) is 0 (e.g. "hard" with x = 1).
    """
    shape = np.shape(win_probs)
    if len(shape) != 1 or shape[0] == 0:
        raise ValueError(f"win_probs: need a non-empty 1-D list, got shape {shape}")
    # Plain floats: a handful of candidates is drawn from once per episode, where
    # numpy's per-call overhead would dominate.
    x = [float(v) for v in win_probs]
    if not all(0.0 <= v <= 1.0 for v in x):  # also refuses NaN
        raise ValueError(f"win_probs: every value must be in [0, 1], got {x}")
    if mode == "hard":
        w = [(1.0 - v) ** power for v in x]
    elif mode == "variance":
        w = [v * (1.0 - v) for v in x]
    elif mode == "uniform":
        w = [1.0] * len(x)
    else:
        raise ValueError(f"mode: expected one of {PFSP_MODES}, got {mode!r}")
    total = math.fsum(w)
    if total <= 0.0:
        return np.full(len(x), 1.0 / len(x))
    return np.array(w) / total


def inverse_cdf(probs: np.ndarray, u: float) -> int:
    """The index i with cumsum(probs)[i - 1] <= u < cumsum(probs)[i], for u in [0, 1):
    with u uniform, i is distributed as ``probs`` (what ``rng.choice`` does, without its
    overhead on a handful of candidates)."""
    total = 0.0
    for i, p in enumerate(probs.tolist()):
        total += p
        if u < total:
            return i
    return len(probs) - 1  # u within rounding of 1
