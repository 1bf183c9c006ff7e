"""Rules of the USV duel: how an episode ends, and the reward terms.

Every term is a small function of distances (metres) or of the agent's result; the env
multiplies it by its weight in ``RewardScales`` and reports each weighted term per step in
``infos[agent]["reward_terms"]``; the reward is their sum.
"""

from __future__ import annotations

from envs.usv.config import RewardScales

# Outcomes (``infos[agent]["outcome"]`` at the last step).
REACHED_TARGET = "reached_target"
CAPTURED = "captured"
TIMEOUT = "timeout"
OUT_OF_BOUNDS = "out_of_bounds"
COLLISION = "collision"
OUTCOMES = (REACHED_TARGET, CAPTURED, TIMEOUT, OUT_OF_BOUNDS, COLLISION)

# What an outcome means for one boat: the name of its terminal reward term.
WIN = "win"
LOSE = "lose"

TERMINAL_TERMS = ("win", "lose", "out_of_bounds", "collision")
ATTACKER_TERMS = ("target_distance", "defender_proximity", "target_progress", *TERMINAL_TERMS)
DEFENDER_TERMS = ("attacker_distance", "closing", "guard", *TERMINAL_TERMS)


def target_distance(d_target: float) -> float:
    """Attacker shaping: the farther from the target, the worse."""
    return -d_target


def defender_proximity(d_enemy: float) -> float:
    """Attacker shaping: -1 / d(attacker, defender), d floored at 1 m to stay bounded."""
    return -1.0 / max(d_enemy, 1.0)


def attacker_distance(d_enemy: float) -> float:
    """Defender shaping: the farther from the attacker, the worse."""
    return -d_enemy


def progress(d_before: float, d_now: float, gamma: float) -> float:
    """Potential-based shaping F = gamma * Phi(s') - Phi(s) with Phi = -distance (metres):
    d_before - gamma * d_now (Ng, Harada and Russell 1999). Under the learner's discount
    gamma its discounted sum over an episode is gamma^T Phi(s_T) - Phi(s_0), whatever
    happens in between; with gamma = 1 it is the metres the distance shrank."""
    return d_before - gamma * d_now


def terminal_reward(result: str, scales: RewardScales) -> float:
    """The terminal term named ``result`` (``win``, ``lose``, ``out_of_bounds``, ``collision``)."""
    if result == WIN:
        return scales.win
    if result == LOSE:
        return -scales.lose
    if result == OUT_OF_BOUNDS:
        return -scales.out_of_bounds
    return -scales.collision


def resolve_outcome(
    attacker_out: bool,
    defender_out: bool,
    d_target: float,
    d_pair: float,
    timed_out: bool,
    target_radius: float,
    capture_radius: float,
    collision_distance: float,
) -> tuple[str, str, str] | None:
    """``(outcome, attacker_result, defender_result)`` if the episode ends now, else None.

    Checked in this order (the first that holds decides):

    1. a boat left the arena: it gets ``out_of_bounds``, the other ``win`` (both out: both
       ``out_of_bounds``);
    2. the attacker is within ``target_radius`` of the target: attacker wins (before capture,
       so a defender parked on the target cannot win by sitting there);
    3. the boats are within ``capture_radius``: defender wins;
    4. the boats are within ``collision_distance`` (hull contact): both get ``collision``;
    5. the step limit: the defender survived, so it wins. A termination, not a time-limit
       truncation (Pardo et al. 2018): the timeout pays an outcome, and the observation's
       ``time_left`` slot shows it coming.
    """
    if attacker_out or defender_out:
        att = OUT_OF_BOUNDS if attacker_out else WIN
        dfd = OUT_OF_BOUNDS if defender_out else WIN
        return OUT_OF_BOUNDS, att, dfd
    if d_target <= target_radius:
        return REACHED_TARGET, WIN, LOSE
    if d_pair <= capture_radius:
        return CAPTURED, LOSE, WIN
    if d_pair <= collision_distance:
        return COLLISION, COLLISION, COLLISION
    if timed_out:
        return TIMEOUT, LOSE, WIN
    return None
