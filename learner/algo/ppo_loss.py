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


def value_loss(values: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
    """0.5 * mean squared error of V against the GAE returns, over the last dimension."""
    return 0.5 * (values - returns).pow(2).mean(-1)


def explained_variance(values, returns) -> float:
    """1 - Var(returns - V) / Var(returns); nan when the returns do not vary."""
    var = float(returns.var())
    return float("nan") if var == 0 else 1.0 - float((returns - values).var()) / var


# -- the gradients, written out (the stacked update's, ``ppo_fast``) --------------------
def _min_weight(unclipped: torch.Tensor, clipped: torch.Tensor, inside: torch.Tensor):
    """The share of ``min(unclipped, clipped)``'s gradient that reaches the ratio (or
    difference) it was computed from, as autograd passes it: all through the smaller side,
    half through each on a tie, and through the clipped side only where the clamp did not
    bind (its bounds included)."""
    to_unclipped = (unclipped < clipped).to(unclipped.dtype) + 0.5 * (unclipped == clipped)
    return to_unclipped + (1.0 - to_unclipped) * inside


def surrogate_loss_grad(
    logp: torch.Tensor,
    logp_old: torch.Tensor,
    adv: torch.Tensor,
    eps: float,
    mode: str = "ratio",
) -> tuple[torch.Tensor, dict[str, torch.Tensor], torch.Tensor]:
    """``surrogate_loss``'s loss and statistics, and the loss's gradient with respect to
    ``logp`` [..., B, K] (each leading index its own loss), without autograd."""
    loss, clipfrac, log_ratio, parts = _surrogate(logp, logp_old, adv, eps, mode)
    if mode == "ratio":
        diff, ratio, unclipped, clipped = parts
        inside = (ratio >= 1.0 - eps) & (ratio <= 1.0 + eps)
        d_ratio = _min_weight(unclipped, clipped, inside) * adv * (-1.0 / adv.shape[-1])
        unbound = (diff >= -LOG_RATIO_LIMIT) & (diff <= LOG_RATIO_LIMIT)
        d_logp = (d_ratio * ratio * unbound).unsqueeze(-1).expand_as(logp)
    else:
        p, diff, a, unclipped, clipped = parts
        inside = (diff >= -eps) & (diff <= eps)
        scale = -1.0 / (diff.shape[-2] * diff.shape[-1])
        d_diff = _min_weight(unclipped, clipped, inside) * a * scale
        d_logp = d_diff * p * (logp <= LOGP_MAX)
    return loss, {"approx_kl": _approx_kl(log_ratio), "clipfrac": clipfrac}, d_logp


def value_loss_grad(values: torch.Tensor, returns: torch.Tensor):
    """``value_loss`` and its gradient with respect to ``values``."""
    err = values - returns
    return 0.5 * err.pow(2).mean(-1), err * (1.0 / err.shape[-1])
