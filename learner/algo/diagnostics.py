"""What one PPO update sees of a policy's own steps and of its borrowed steps, apart: the
measurements behind the selector's options (SPEC, "Effective trajectory selector").

Per policy and update, for each group of ``GROUPS`` (own steps, borrowed steps):

- before the epochs (``batch_stats``, from the batch alone, on every update path): the
  advantages' mean, standard deviation and fraction positive, before normalisation; the
  critic's error, the mean of (V - return target)^2; and the *start ratio* pi / mu of the
  learner's policy at the update's start against the log-probs the steps were acted with:
  its 10 / 50 / 90 % quantiles, the mean |log ratio| and the fraction outside
  [1 - eps, 1 + eps]. Own steps acted with the newest weights have ratio 1; a borrowed
  step's says how far the donor's behaviour is from the learner's;
- over the epochs (``ratio_stats``, from the log-probs every minibatch step computed anyway):
  the ratio that PPO's surrogate clips, pi_theta / pi_old: its mean, 10 / 50 / 90 %
  quantiles, mean |log ratio|, and the clip fraction (``surrogate_loss``'s clipfrac, in
  the update's ratio mode, pooled over all minibatch steps).

A group without steps gives nan (null in metrics.jsonl). Plain torch, cheap: a few
reductions over tensors the update holds.
"""

from __future__ import annotations

import torch

from learner.algo.ppo_loss import LOG_RATIO_LIMIT, LOGP_MAX

GROUPS = ("own", "borrowed")
QUANTILES = (0.1, 0.5, 0.9)
BATCH_NAMES = (
    "adv_mean",
    "adv_std",
    "adv_pos",
    "value_mse",
    "start_ratio_q10",
    "start_ratio_q50",
    "start_ratio_q90",
    "start_abs_log_ratio",
    "start_clipfrac",
)
RATIO_NAMES = ("ratio_mean", "ratio_q10", "ratio_q50", "ratio_q90", "abs_log_ratio", "clipfrac")
# the trainers' statistics that belong with the selector's (``<pid>/selector/<name>``)
RATIO_KEYS = frozenset(f"{g}_{name}" for g in GROUPS for name in RATIO_NAMES)


def _nan() -> float:
    return float("nan")


def _quantiles(x: torch.Tensor) -> list[float]:
    q = torch.tensor(QUANTILES, dtype=torch.float64, device=x.device)
    return torch.quantile(x.double(), q).tolist()


def _ratio_part(log_ratio: torch.Tensor, clipped: torch.Tensor, prefix: str) -> dict:
    """``RATIO_NAMES`` of one group, prefixed: ``log_ratio`` [n] and ``clipped`` [n]
    (``clipped_fraction``)."""
    if log_ratio.numel() == 0:
        return {f"{prefix}{name}": _nan() for name in RATIO_NAMES}
    ratio = log_ratio.double().exp()
    q10, q50, q90 = _quantiles(ratio)
    values = (
        float(ratio.mean()),
        q10,
        q50,
        q90,
        float(log_ratio.double().abs().mean()),
        float(clipped.double().mean()),
    )
    return {f"{prefix}{name}": v for name, v in zip(RATIO_NAMES, values, strict=True)}


def clipped_fraction(
    logp: torch.Tensor, logp_old: torch.Tensor, eps: float, mode: str
) -> torch.Tensor:
    """Per step [...], whether ``surrogate_loss``'s clip binds there: |r - 1| > eps in
    ``ratio`` mode, the fraction of the K action dimensions with |p - p_old| > eps in
    ``difference`` mode (their mean over the steps is its clipfrac)."""
    if mode == "ratio":
        log_ratio = (logp.sum(-1) - logp_old.sum(-1)).clamp(-LOG_RATIO_LIMIT, LOG_RATIO_LIMIT)
        return ((log_ratio.exp() - 1.0).abs() > eps).float()
    p = logp.clamp(max=LOGP_MAX).exp()
    diff = p - logp_old.clamp(max=LOGP_MAX).exp()
    return (diff.abs() > eps).float().mean(-1)


def ratio_stats(
    logp: torch.Tensor,
    logp_old: torch.Tensor,
    borrowed: torch.Tensor,
    eps: float,
    mode: str,
) -> dict[str, float]:
    """``RATIO_KEYS`` of the steps of an update's epochs: ``logp`` [..., K] the log-probs
    each minibatch step computed, ``logp_old`` [..., K] the surrogate's old log-probs of
    the same samples, ``borrowed`` [...] which are borrowed (leading dimensions flattened:
    the order does not matter)."""
    k = logp.shape[-1]
    logp, logp_old = logp.reshape(-1, k), logp_old.reshape(-1, k)
    borrowed = borrowed.reshape(-1).bool()
    log_ratio = (logp.sum(-1) - logp_old.sum(-1)).clamp(-LOG_RATIO_LIMIT, LOG_RATIO_LIMIT)
    clipped = clipped_fraction(logp, logp_old, eps, mode)
    out: dict[str, float] = {}
    for group, mask in zip(GROUPS, (~borrowed, borrowed), strict=True):
        out.update(_ratio_part(log_ratio[mask], clipped[mask], f"{group}_"))
    return out


def empty_batch_stats() -> dict[str, float]:
    """``batch_stats`` of a policy without a batch this round: nan throughout."""
    return {f"{g}_{name}": _nan() for g in GROUPS for name in BATCH_NAMES}


def batch_stats(
    advantages: torch.Tensor,
    values: torch.Tensor,
    returns: torch.Tensor,
    log_rho: torch.Tensor,
    borrowed: torch.Tensor,
    eps: float,
) -> dict[str, float]:
    """``<group>_<BATCH_NAMES>`` of one policy's batch [B]: its advantages before
    normalisation, the values and return targets, ``log_rho`` = log pi - log mu (the
    learner's log-prob at the update's start minus the behaviour's, summed over the action
    dimensions) and the borrowed mask."""
    out: dict[str, float] = {}
    borrowed = borrowed.bool()
    for group, mask in zip(GROUPS, (~borrowed, borrowed), strict=True):
        p = f"{group}_"
        adv, lr = advantages[mask].double(), log_rho[mask].double()
        if adv.numel() == 0:
            out.update({f"{p}{name}": _nan() for name in BATCH_NAMES})
            continue
        out[f"{p}adv_mean"] = float(adv.mean())
        out[f"{p}adv_std"] = float(adv.std()) if adv.numel() > 1 else _nan()
        out[f"{p}adv_pos"] = float((adv > 0).double().mean())
        out[f"{p}value_mse"] = float((values[mask].double() - returns[mask].double()).pow(2).mean())
        lr = lr.clamp(-LOG_RATIO_LIMIT, LOG_RATIO_LIMIT)
        q10, q50, q90 = _quantiles(lr.exp())
        out[f"{p}start_ratio_q10"], out[f"{p}start_ratio_q50"] = q10, q50
        out[f"{p}start_ratio_q90"] = q90
        out[f"{p}start_abs_log_ratio"] = float(lr.abs().mean())
        out[f"{p}start_clipfrac"] = float(((lr.exp() - 1.0).abs() > eps).double().mean())
    return out
