"""The PPO epochs of one policy spread over the ranks of a ``torch.distributed`` group
(data parallel; gloo on CPU, NCCL on GPU). Plain torch: no Ray here.

Each rank holds a shard of the policy's batch; the global batch is the shards laid end to
end in rank order. Per rank, everything is what ``PPOAlgorithm.train_batch`` (the plain
loop, not the stacked ``ppo_fast`` path) does on the global batch:

- the same minibatches in the same order: each epoch's permutation of the ``n`` global
  indices is drawn from the algorithm's generator, which every rank holds in the same state
  (the same seed and the same draws before), and a rank trains on the indices of each
  minibatch that fall in its shard (its share; it may be empty);
- the same loss, ``minibatch_loss``'s terms: the advantages are normalised by the mean and
  standard deviation of the whole global minibatch (``global_mean_std``), and each
  rank's mean loss is weighted by its share ``k / mb``, so that the all-reduced sum of the
  gradients is the gradient of the global minibatch's loss;
- the same gradient-norm clip (``ppo.grad_clip``, actor and critic apart or jointly),
  computed on the all-reduced gradients, identical on every rank;
- the same Adam step, on the same gradients from the same state: the ranks' parameters
  stay equal (``sync_parameters`` makes them equal at the start).

The differences are float rounding: a sum over ranks adds in another order than one sum
over the minibatch (the parameters at most 9e-8 apart after an update of 8 steps,
``tests/learner/algo/test_ddp.py``); a group of one is train_batch to the bit.
The statistics are train_batch's, of the global batch: the loss terms all-reduced once at
the end, the explained variance of the values and returns gathered from the ranks.

Per minibatch the ranks meet twice: an all-gather of the advantages' count, sum and
squared deviations (three numbers a rank) and one flat all-reduce of the gradients (all
the actor's and critic's parameters). torch's ``DistributedDataParallel`` wrapper is not
used: it averages gradients over equal shares, and the advantage statistics need a
collective inside the loss anyway.

What runs before, per rank: ``PPOAlgorithm.batches`` (the selector, GAE, the dropped
unlikely steps) decides the global batch; how it is cut into shards is the caller's.
Every rank must call ``train_shard`` for every policy in the same order, with the same
``cfg`` and ``ent_coef``: the collectives pair up by order.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.distributed as dist

from learner.algo.networks import Actor, Critic
from learner.algo.ppo_loss import (
    WEIGHT,
    bound_loss,
    explained_variance,
    surrogate_loss,
    value_loss,
)
from learner.contract import columns as C
from learner.contract.config import PPOConfig

TERMS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac")  # train_batch's


def backend_for(device: str | torch.device) -> str:
    """The collective backend for parameters on ``device``: NCCL on GPU, gloo on CPU."""
    return "nccl" if torch.device(device).type == "cuda" else "gloo"


def sync_parameters(modules: list[torch.nn.Module], group=None) -> None:
    """Every rank's parameters become rank 0's (call once, before the first update)."""
    src = dist.get_global_rank(group, 0) if group is not None else 0
    params = [p for module in modules for p in module.parameters()]
    with torch.no_grad():
        flat = torch.cat([p.reshape(-1) for p in params])
        dist.broadcast(flat, src=src, group=group)
        start = 0
        for p in params:
            p.copy_(flat[start : start + p.numel()].view_as(p))
            start += p.numel()


def shard_sizes(n_local: int, device: torch.device, group=None) -> list[int]:
    """Every rank's shard size, in rank order."""
    sizes = [torch.zeros(1, dtype=torch.int64, device=device) for _ in range(_size(group))]
    dist.all_gather(sizes, torch.tensor([n_local], dtype=torch.int64, device=device), group)
    return [int(s) for s in sizes]


def train_shard(
    actor: Actor,
    critic: Critic,
    optim: torch.optim.Optimizer,
    shard: dict[str, torch.Tensor],
    cfg: PPOConfig,
    rng: np.random.Generator,
    ent_coef: float,
    group=None,
) -> dict[str, float]:
    """``train_batch`` on the global batch whose part ``shard`` this rank holds: every rank
    calls it at once, with its own shard and an equal ``rng``. Returns train_batch's
    statistics of the global batch (the same on every rank)."""
    device = shard[C.OBS].device
    sizes = shard_sizes(int(shard[C.OBS].shape[0]), device, group)
    lo = sum(sizes[: dist.get_rank(group)])
    hi, n = lo + sizes[dist.get_rank(group)], sum(sizes)
    mb = min(cfg.minibatch_size, n)
    params = [*actor.parameters(), *critic.parameters()]
    sums = torch.zeros(len(TERMS), dtype=torch.float64, device=device)
    steps = 0
    for _ in range(cfg.epochs):
        order = torch.as_tensor(rng.permutation(n), device=device)
        for start in range(0, n - mb + 1, mb):
            idx = order[start : start + mb]
            local = idx[(idx >= lo) & (idx < hi)] - lo
            optim.zero_grad(set_to_none=True)
            terms = share_loss(actor, critic, shard, local, mb, cfg, ent_coef, group)
            all_reduce_gradients(params, group)
            if cfg.grad_clip == "separate":  # the critic's gradient cannot shrink the actor's
                torch.nn.utils.clip_grad_norm_(actor.parameters(), cfg.max_grad_norm)
                torch.nn.utils.clip_grad_norm_(critic.parameters(), cfg.max_grad_norm)
            else:
                torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
            optim.step()
            sums += terms
            steps += 1
    dist.all_reduce(sums, group=group)  # each rank's share-weighted terms: the global means
    out = {key: float(value) / max(steps, 1) for key, value in zip(TERMS, sums, strict=True)}
    values, returns = (gather(shard[key], sizes, group) for key in (C.VALUES, C.RETURNS))
    out["explained_variance"] = explained_variance(values.cpu().numpy(), returns.cpu().numpy())
    out["samples"] = float(n)
    return out


def share_loss(
    actor: Actor,
    critic: Critic,
    shard: dict[str, torch.Tensor],
    local: torch.Tensor,
    mb: int,
    cfg: PPOConfig,
    ent_coef: float,
    group=None,
) -> torch.Tensor:
    """Backpropagate this rank's part of ``minibatch_loss`` of a global minibatch of ``mb``
    transitions, of which it holds ``local``: its mean loss x ``k / mb``. Returns its terms
    [5] (``TERMS``), weighted the same, as float64."""
    k = int(local.shape[0])
    adv = shard[C.ADVANTAGES][local]
    if cfg.norm_adv and mb > 1:
        mean, std = global_mean_std(adv, mb, group)
        adv = (adv - mean) / (std + 1e-8)
    if WEIGHT in shard:  # a fixed weight of each step's surrogate (V-trace's rho)
        adv = adv * shard[WEIGHT][local]
    if k == 0:  # no transition of this minibatch here: a zero gradient, to the all-reduce
        for p in [*actor.parameters(), *critic.parameters()]:
            p.grad = torch.zeros_like(p)
        return torch.zeros(len(TERMS), dtype=torch.float64, device=local.device)
    pi = actor.distribution(shard[C.OBS][local])
    logp, entropy = actor.log_prob_of(pi, shard[C.ACTIONS][local])
    pg_loss, pg_stats = surrogate_loss(logp, shard[C.LOGP][local], adv, cfg.eps(), cfg.ratio_mode)
    v_loss = value_loss(critic(shard[C.CRITIC_OBS][local]), shard[C.RETURNS][local])
    ent = entropy.mean()
    loss = pg_loss + cfg.vf_coef * v_loss - ent_coef * ent
    if cfg.bound_coef and not actor.discrete:  # a mean over the samples, as the others
        loss = loss + cfg.bound_coef * bound_loss(pi.mean, actor.low, actor.high)
    share = k / mb
    (loss * share).backward()
    terms = torch.stack([pg_loss, v_loss, ent, pg_stats["approx_kl"], pg_stats["clipfrac"]])
    return terms.detach().double() * share


def global_mean_std(x: torch.Tensor, n: int, group=None) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and standard deviation (Bessel's ``n - 1``, as ``torch.std``) of the ``n`` values
    that the ranks' ``x`` hold together, in one all-gather of each rank's count, sum and
    squared deviations from its own mean, combined as Chan et al.'s parallel variance:
    M2 = sum_r M2_r + sum_r k_r (mean_r - mean)^2. A group of one takes torch's own, so
    that it is train_batch to the bit."""
    if _size(group) == 1:
        return x.mean(), x.std()
    k = x.shape[0]
    local_mean = x.double().mean() if k else x.new_zeros((), dtype=torch.float64)
    local = torch.stack(
        [
            torch.tensor(float(k), dtype=torch.float64, device=x.device),
            x.double().sum(),
            (x.double() - local_mean).pow(2).sum(),
        ]
    )
    parts = [torch.empty_like(local) for _ in range(_size(group))]
    dist.all_gather(parts, local, group)
    counts, sums, m2s = torch.stack(parts).unbind(-1)
    mean = sums.sum() / n
    means = torch.where(counts > 0, sums / counts.clamp(min=1), mean)
    m2 = m2s.sum() + (counts * (means - mean).pow(2)).sum()
    return mean.to(x.dtype), (m2 / (n - 1)).sqrt().to(x.dtype)


def all_reduce_gradients(params: list[torch.Tensor], group=None) -> None:
    """Sum the ranks' gradients of ``params`` in place: one all-reduce of a flat buffer."""
    grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat, group=group)
    start = 0
    for p in params:
        size = p.numel()
        p.grad = flat[start : start + size].view_as(p).clone()
        start += size


def gather(x: torch.Tensor, sizes: list[int], group=None) -> torch.Tensor:
    """The ranks' ``x`` (of ``sizes[rank]`` rows) laid end to end in rank order, on every
    rank (padded to the largest for the all-gather, then cut)."""
    longest = max(sizes)
    padded = torch.zeros((longest, *x.shape[1:]), dtype=x.dtype, device=x.device)
    padded[: x.shape[0]] = x
    parts = [torch.empty_like(padded) for _ in sizes]
    dist.all_gather(parts, padded, group)
    return torch.cat([part[:size] for part, size in zip(parts, sizes, strict=True)])


def _size(group=None) -> int:
    return dist.get_world_size(group)
