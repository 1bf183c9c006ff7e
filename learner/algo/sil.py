"""Self-imitation (Oh et al. 2018, "Self-Imitation Learning", Sec. 3, Eq. 1-3): imitate
the actions of past good trajectories only where their return beats the critic's value.

With R the discounted return of a step (bootstrapped where its episode was cut) and
(x)+ = max(x, 0):

    L_sil = -log pi(a | s) (R - V(s))+  +  beta 0.5 ((R - V(s))+)^2,

the first term's (R - V)+ a fixed weight (no gradient), beta the value loss's weight (the
paper's beta^sil, 0.01). Where the critic already expects the return (R <= V) the step
contributes nothing. ``selector.mode: sil`` trains it on the round's effective
trajectories, own and borrowed, after the PPO epochs (``PPOAlgorithm.train_sil``), in
place of borrowing them into the PPO batch.
"""

from __future__ import annotations

import torch

# the statistics of ``PPOAlgorithm.train_sil`` (``<pid>/selector/<name>``)
SIL_KEYS = frozenset({"sil_policy_loss", "sil_value_loss", "sil_positive", "sil_samples"})


def sil_loss(
    logp: torch.Tensor, values: torch.Tensor, returns: torch.Tensor, value_coef: float
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The loss of a minibatch, ``logp`` [B, K] (per action dimension), ``values`` and
    ``returns`` [B], means over B; and its two terms (``sil_policy_loss``,
    ``sil_value_loss``) and the fraction of steps whose return beats the value
    (``sil_positive``)."""
    gap = (returns - values).clamp(min=0.0)
    policy = -(logp.sum(-1) * gap.detach()).mean()
    value = 0.5 * gap.pow(2).mean()
    positive = (returns > values).float().mean()
    terms = {"sil_policy_loss": policy, "sil_value_loss": value, "sil_positive": positive}
    return policy + value_coef * value, terms
