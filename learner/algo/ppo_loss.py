"""The PPO losses, written out as in the papers.

Two ratio modes (SPEC section 1):

- ``ratio`` (Schulman et al. 2017): r = exp(logp - logp_old), clipped to
  [1 - eps, 1 + eps]; L = -mean(min(r A, clip(r) A)).
- ``difference`` (the MPO paper, Sec. 4.3): r = p - p_old with probabilities
  (densities, per action dimension, for Box actions), clipped to [-eps, eps];
  L = -mean(min(r A, clip(r) A)). It avoids dividing by a vanishing p_old.

Both are safe when probabilities are tiny: log-ratios are clamped before
``exp`` and log-probs before they become probabilities.

The means run over the minibatch dimensions only: leading dimensions (the policies of the
stacked update, ``ppo_fast``) give one loss per policy.
"""

from __future__ import annotations

import torch

LOG_RATIO_LIMIT = 20.0  # exp(20) ~ 5e8: a bigger ratio only means "clipped"
LOGP_MAX = 10.0  # a density above e^10 is treated as e^10

# Columns the learner adds to a policy's batch (``PPOAlgorithm.batch``), beside
# ``learner.contract.columns``' derived ones:
LEARNER_LOGP = "learner_logp"  # [B, K]: the learner's log-probs of the actions, at the start
LOG_RHO = "log_rho"  # [B]: LEARNER_LOGP - the behaviour's LOGP, summed over K: log pi / mu
# [B]: a fixed weight of each step's surrogate term, applied to its advantage after the
# normalisation (selector.borrowed_weight "vtrace": V-trace's rho on borrowed steps, 1 on
# own ones); absent: 1 throughout
WEIGHT = "weight"


def surrogate_loss(
    logp: torch.Tensor,
    logp_old: torch.Tensor,
    adv: torch.Tensor,
    eps: float,
    mode: str = "ratio",
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Clipped policy loss. ``logp``, ``logp_old``: [..., B, K] per action dimension
    (K = 1 for Discrete); ``adv``: [..., B]. Returns the loss [...] and statistics
    (``approx_kl``, ``clipfrac``) as in CleanRL."""
    loss, clipfrac, log_ratio, _ = _surrogate(logp, logp_old, adv, eps, mode)
    with torch.no_grad():
        approx_kl = _approx_kl(log_ratio)
    return loss, {"approx_kl": approx_kl.detach(), "clipfrac": clipfrac.detach()}


def _surrogate(logp, logp_old, adv, eps: float, mode: str):
    """The loss [...], clipfrac [...], the clamped log-ratio [..., B], and what the loss's
    gradient needs: ``(sum of log-ratios before the clamp, ratio, unclipped, clipped)``
    [..., B] each in ``ratio`` mode, ``(p, diff, adv [..., B, 1], unclipped, clipped)``
    [..., B, K] in ``difference`` mode."""
    if mode == "ratio":
        diff = logp.sum(-1) - logp_old.sum(-1)
        log_ratio = diff.clamp(-LOG_RATIO_LIMIT, LOG_RATIO_LIMIT)
        ratio = log_ratio.exp()
        unclipped = ratio * adv
        clipped = ratio.clamp(1.0 - eps, 1.0 + eps) * adv
        loss = -torch.min(unclipped, clipped).mean(-1)
        clipfrac = ((ratio - 1.0).abs() > eps).float().mean(-1)
        return loss, clipfrac, log_ratio, (diff, ratio, unclipped, clipped)
    if mode == "difference":
        p = logp.clamp(max=LOGP_MAX).exp()
        diff = p - logp_old.clamp(max=LOGP_MAX).exp()
        a = adv.unsqueeze(-1)
        unclipped = diff * a
        clipped = diff.clamp(-eps, eps) * a
        loss = -torch.min(unclipped, clipped).mean((-2, -1))
        clipfrac = (diff.abs() > eps).float().mean((-2, -1))
        log_ratio = (logp.sum(-1) - logp_old.sum(-1)).clamp(-LOG_RATIO_LIMIT, LOG_RATIO_LIMIT)
        return loss, clipfrac, log_ratio, (p, diff, a, unclipped, clipped)
    raise ValueError(f"ratio_mode: unknown {mode!r}")


def _approx_kl(log_ratio: torch.Tensor) -> torch.Tensor:
    """http://joschu.net/blog/kl-approx.html, the estimator CleanRL logs."""
    return ((log_ratio.exp() - 1.0) - log_ratio).mean(-1)


def bound_loss(mean: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """How far a Gaussian's means [..., B, K] lie beyond the action bounds ``low``, ``high``
    [K]: the mean over B of sum_k (relu(mean - high)^2 + relu(low - mean)^2) (rl_games'
    ``bounds_loss``, at the bounds themselves). Zero inside the bounds. Its weight is
    ``ppo.bound_coef``: a mean far outside steers as the bound does (the env clips the
    action), so nothing is learnt from its noise, and the loss brings it back."""
    return _excess(mean, low, high).pow(2).sum(-1).mean(-1)


def _excess(mean, low, high) -> torch.Tensor:
    """mean - high above the bound, mean - low below it, 0 between (signed)."""
    return (mean - high).clamp(min=0.0) - (low - mean).clamp(min=0.0)


def value_loss(values: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
    """0.5 * mean squared error of V against the GAE returns, over the last dimension."""
    return 0.5 * (values - returns).pow(2).mean(-1)


def explained_variance(values, returns) -> float:
    """1 - Var(returns - V) / Var(returns); nan when the returns do not vary."""
    var = float(returns.var())
    return float("nan") if var == 0 else 1.0 - float((returns - values).var()) / var


# -- the gradients, written out (the stacked update's, ``ppo_fast``) --------------------
# Only the gradient is computed per minibatch; the losses and statistics of an update are
# ``surrogate_loss``'s and ``value_loss``'s, evaluated once on what its minibatches kept.
def surrogate_old(logp_old: torch.Tensor, mode: str) -> torch.Tensor:
    """What ``surrogate_grad`` needs of the behaviour log-probs [..., B, K], computed once
    for every minibatch of an update: their sum over K (``ratio``), or the densities
    (``difference``)."""
    if mode == "ratio":
        return logp_old.sum(-1)
    return logp_old.clamp(max=LOGP_MAX).exp()


def surrogate_grad(
    logp: torch.Tensor, old: torch.Tensor, adv: torch.Tensor, eps: float, mode: str
) -> torch.Tensor:
    """``surrogate_loss``'s gradient with respect to ``logp`` [..., B, K] (each leading
    index its own loss), as autograd gives it, without autograd; ``old`` is
    ``surrogate_old(logp_old, mode)``. In ``ratio`` mode the gradient is the same for
    every action dimension and comes as [..., B, 1].

    Per sample the gradient of ``min(unclipped, clipped)`` reaches the ratio (or the
    difference) where the clamp did not bind (its bounds included: there the two sides
    tie and autograd passes half through each, the whole in sum), or where the unclipped
    side is the smaller; elsewhere it stops at the clamp. On a tie outside the bounds
    both sides are zero, and so is the advantage the gradient is a multiple of."""
    if mode == "ratio":
        diff = logp.sum(-1) - old
        log_ratio = diff.clamp(-LOG_RATIO_LIMIT, LOG_RATIO_LIMIT)
        ratio = log_ratio.exp()
        clipped = ratio.clamp(1.0 - eps, 1.0 + eps)
        unclipped = ratio * adv
        flows = (unclipped < clipped * adv) | (clipped == ratio)
        flows &= log_ratio == diff  # the log-ratio's clamp passes the gradient
        # d(-mean(r A))/d logp_k = -r A / B, for every action dimension k
        d = torch.where(flows, unclipped, 0.0).mul_(-1.0 / adv.shape[-1])
        return d.unsqueeze(-1)  # [..., B, 1]: the same for every k
    if mode == "difference":
        p = logp.clamp(max=LOGP_MAX).exp()
        diff = p - old
        a = adv.unsqueeze(-1)
        clipped = diff.clamp(-eps, eps)
        unclipped = diff * a
        flows = (unclipped < clipped * a) | (clipped == diff)
        flows &= logp <= LOGP_MAX  # the density's clamp passes the gradient
        # d(-mean(d A))/d logp_k = -p_k A / (B K)
        return torch.where(flows, p * a, 0.0).mul_(-1.0 / (diff.shape[-2] * diff.shape[-1]))
    raise ValueError(f"ratio_mode: unknown {mode!r}")


def bound_grad(mean: torch.Tensor, low, high, coef: float) -> torch.Tensor:
    """The gradient of ``coef`` x ``bound_loss`` with respect to ``mean`` [..., B, K]."""
    return _excess(mean, low, high).mul_(2.0 * coef / mean.shape[-2])


def value_grad(values: torch.Tensor, returns: torch.Tensor, coef: float) -> torch.Tensor:
    """The gradient of ``coef`` x ``value_loss`` with respect to ``values`` [..., B]."""
    return (values - returns).mul_(coef / values.shape[-1])
