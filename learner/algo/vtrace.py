"""V-trace (Espeholt et al. 2018, "IMPALA", Sec. 4.1), as a reversed loop: value targets
and policy-gradient advantages of a trajectory that another policy mu acted, for a
learner pi, corrected by truncated importance weights.

With the ratio pi(a_t | x_t) / mu(a_t | x_t) of each step, rho_t = min(rho_bar, ratio) and
c_t = lambda min(c_bar, ratio) (lambda mixed into the traces as rlax's ``vtrace`` does, there
with c_bar = 1; lambda = 1 is the paper's definition):

    v_s - V(x_s) = rho_s delta_s + gamma c_s (v_{s+1} - V(x_{s+1})),
    delta_s = r_s + gamma V(x_{s+1}) - V(x_s),

and the policy gradient's advantage at s is rho_s (q_s - V(x_s)) with
q_s = r_s + gamma (lambda v_{s+1} + (1 - lambda) V(x_{s+1})) (rlax's
``vtrace_td_error_and_advantage``; lambda = 1 is the paper's r_s + gamma v_{s+1}); after the
last step V is the bootstrap value, 0 where the trajectory terminated. On-policy (ratio 1,
rho_bar and c_bar at least 1) the targets and the advantages are GAE(lambda)'s.
"""

from __future__ import annotations

import numpy as np


def vtrace(
    rewards: np.ndarray,
    values: np.ndarray,
    last_value: float,
    terminated: bool,
    log_rho: np.ndarray,
    gamma: float,
    lam: float,
    rho_bar: float,
    c_bar: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advantages, targets and truncated importance weights of one trajectory.

    rewards, values, log_rho: [T] (``log_rho`` = log pi - log mu of each step's action);
    ``last_value`` is V after the last step, used only when the trajectory was cut
    (``terminated`` False). Returns ``(advantages [T], targets [T], rho [T])``: the
    advantages are q_s - V(x_s), *without* the factor rho_s, which the caller applies as the
    step's fixed weight (``PPOAlgorithm``: after the advantages are normalised).
    """
    T = len(rewards)
    ratio = np.exp(np.clip(np.asarray(log_rho, np.float64), -20.0, 20.0))
    rho = np.minimum(rho_bar, ratio)
    c = lam * np.minimum(c_bar, ratio)
    values = np.asarray(values, np.float64)
    after = np.append(values[1:], 0.0 if terminated else float(last_value))  # V(x_{s+1})
    adv = np.zeros(T, np.float64)
    targets = np.zeros(T, np.float64)
    running = 0.0  # v_{s+1} - V(x_{s+1}); 0 after the last step
    for s in reversed(range(T)):
        q = rewards[s] + gamma * (after[s] + lam * running)
        adv[s] = q - values[s]
        running = rho[s] * (rewards[s] + gamma * after[s] - values[s]) + gamma * c[s] * running
        targets[s] = values[s] + running
    return adv.astype(np.float32), targets.astype(np.float32), rho.astype(np.float32)
