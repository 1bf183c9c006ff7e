"""The PPO epochs of several policies at once (``ppo.fast_update``), at the same math.

``PPOAlgorithm.train_batch`` trains one policy at a time: per minibatch a forward and a
backward pass of its actor and critic, a gradient clip and an Adam step, each some dozens
of small torch calls. Here the policies of one architecture (the same parameter shapes,
head and minibatch size) train together: their actor and critic parameters lie in one
[P, D] buffer, a row per policy, and each layer is one batched matmul over the P policies.
Per policy, everything is what the plain loop does:

- the same minibatches in the same order: each epoch's permutation is drawn from the
  algorithm's generator in the order ``update`` draws them (policy by policy, epoch by
  epoch), and policy p's k-th step is on its own k-th minibatch. A policy with fewer
  minibatches than others of its group sits its last steps out: rows are ordered by step
  count, so the policies still training are always a prefix ``[:a]``;
- the same loss, ``surrogate_loss`` and ``value_loss`` with one value per policy, and its
  gradient as autograd would give it, written out (``ppo_loss.surrogate_grad``,
  ``value_grad``, and the heads' chain rules here; each policy's parameters get only its
  own loss's gradient). A step computes the gradient only; the losses and statistics are
  evaluated once at the end, on what each step kept (its log-probs, entropy and values);
- the gradient-norm clip per policy, actor and critic apart or jointly (``ppo.grad_clip``);
- Adam per policy with its own step count (torch's fused Adam kernel, a row per policy).

The parameters and Adam's moments are copied in from the policies' modules and optimisers
before the epochs and back after, so the plain path and checkpoints see the usual state.
The statistics are read from the device once, at the end.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from learner.algo import diagnostics
from learner.algo.networks import Actor, Critic
from learner.algo.ppo_loss import (
    WEIGHT,
    bound_grad,
    explained_variance,
    surrogate_grad,
    surrogate_loss,
    surrogate_old,
    value_grad,
    value_loss,
)
from learner.contract import columns as C
from learner.contract.config import PPOConfig

LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
TERMS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac")  # train_batch's
TRAINED = (C.OBS, C.CRITIC_OBS, C.ACTIONS, C.LOGP, C.ADVANTAGES, C.RETURNS)
OLD = "old"  # _inputs' column: surrogate_old of the behaviour log-probs


def train_stacked(
    batches: dict[str, dict[str, torch.Tensor]],
    actors: dict[str, Actor],
    critics: dict[str, Critic],
    optims: dict[str, torch.optim.Optimizer],
    cfg: PPOConfig,
    rng: np.random.Generator,
    ent_coef: float,
    split: bool = False,
) -> dict[str, dict[str, float]]:
    """What ``train_batch(pid, batch, ent_coef, split)`` gives for each policy of
    ``batches`` in turn (statistics, parameters, Adam state, ``rng`` after), the policies of
    one architecture trained together."""
    orders = {
        pid: [rng.permutation(int(batch[C.OBS].shape[0])) for _ in range(cfg.epochs)]
        for pid, batch in batches.items()
    }
    groups: dict[tuple, list[str]] = {}
    for pid, batch in batches.items():
        key = _signature(actors[pid], critics[pid], optims[pid], batch, cfg)
        groups.setdefault(key, []).append(pid)
    out: dict[str, dict[str, float]] = {}
    for pids in groups.values():
        # the most minibatches first, so that the policies still training are a prefix
        pids.sort(key=lambda p: -int(batches[p][C.OBS].shape[0]))
        group = StackedGroup(
            [actors[p] for p in pids], [critics[p] for p in pids], [optims[p] for p in pids]
        )
        stats = group.train(
            [batches[p] for p in pids], [orders[p] for p in pids], cfg, ent_coef, split
        )
        group.write_back()
        out.update(zip(pids, stats, strict=True))
    return {pid: out[pid] for pid in batches}


def _signature(actor, critic, optim, batch, cfg: PPOConfig) -> tuple:
    """Policies with equal signatures can be stacked: the same shapes, head, action bounds,
    minibatch size and Adam settings."""
    group = optim.param_groups[0]
    n = int(batch[C.OBS].shape[0])
    bounds = () if actor.discrete else (tuple(actor.low.tolist()), tuple(actor.high.tolist()))
    return (
        actor.discrete,
        bounds,
        tuple(tuple(p.shape) for p in (*actor.parameters(), *critic.parameters())),
        min(cfg.minibatch_size, n),
        group["lr"],
        tuple(group["betas"]),
        group["eps"],
    )


class StackedGroup:
    """The actors and critics of P policies of one architecture, their parameters stacked:
    row p of ``flat`` [P, D] holds policy p's actor parameters, then its critic's, in
    ``parameters()`` order."""

    def __init__(self, actors: list[Actor], critics: list[Critic], optims: list):
        self.actors, self.critics, self.optims = actors, critics, optims
        self.discrete = actors[0].discrete
        names = [name for name, _ in actors[0].named_parameters()]
        self.n_actor = len(names)
        self.log_std_at = None if self.discrete else names.index("log_std")
        if not self.discrete:  # ppo.bound_coef's (the same in a group: _signature)
            self.low, self.high = actors[0].low, actors[0].high
        self.shapes = [p.shape for p in _params(actors[0], critics[0])]
        self.sizes = [math.prod(s) for s in self.shapes]
        self.actor_size = sum(self.sizes[: self.n_actor])
        with torch.no_grad():
            self.flat = torch.stack(
                [_row(_params(a, c)) for a, c in zip(actors, critics, strict=True)]
            )
        self.grad = torch.zeros_like(self.flat)
        self._views: dict[int, tuple[list[torch.Tensor], list[torch.Tensor]]] = {}
        self._layers: dict = {}  # _nets' and _clipped's views, per prefix length
        # Adam's state: one row per policy, so that each keeps its own step count
        self.rows = [self.flat[p] for p in range(len(actors))]
        self.grad_rows = [self.grad[p] for p in range(len(actors))]
        group = optims[0].param_groups[0]
        if group["weight_decay"] or group["amsgrad"] or group["maximize"]:
            raise ValueError("the stacked update runs plain Adam (no weight decay or AMSGrad)")
        self.lr, (self.beta1, self.beta2), self.eps = group["lr"], group["betas"], group["eps"]
        states = [
            _adam_row(optim, _params(actor, critic), row)
            for row, actor, critic, optim in zip(self.rows, actors, critics, optims, strict=True)
        ]
        self.steps = [state["step"] for state in states]
        self.exp_avg = [state["exp_avg"] for state in states]
        self.exp_avg_sq = [state["exp_avg_sq"] for state in states]

    def views(self, a: int) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """The first ``a`` policies' parameters and gradients as [a, *shape] views of
        ``flat`` and ``grad`` (one pair of lists per prefix length, made once)."""
        if a not in self._views:
            self._views[a] = (self.split(self.flat[:a].detach()), self.split(self.grad[:a]))
        return self._views[a]

    def split(self, rows: torch.Tensor) -> list[torch.Tensor]:
        """``rows`` [a, D] (or [D]) as views, one per parameter, [a, *shape] (or shape)."""
        views, start = [], 0
        lead = rows.shape[:-1]
        for shape, size in zip(self.shapes, self.sizes, strict=True):
            views.append(rows[..., start : start + size].view(*lead, *shape))
            start += size
        return views

    def _nets(self, a: int) -> dict:
        """The first ``a`` policies' layers as ``_forward`` and ``_backward`` take them
        (views of ``flat`` and ``grad``, made once per prefix length)."""
        if a not in self._layers:
            params, grads = self.views(a)
            keep = [i for i in range(self.n_actor) if i != self.log_std_at]
            nets = {
                "actor": [params[i] for i in keep],
                "critic": params[self.n_actor :],
                "actor_grads": [grads[i] for i in keep],
                "critic_grads": grads[self.n_actor :],
                "log_std": None if self.discrete else params[self.log_std_at],
                "log_std_grad": None if self.discrete else grads[self.log_std_at],
            }
            nets["actor_fwd"] = _forward_layers(nets["actor"])
            nets["critic_fwd"] = _forward_layers(nets["critic"])
            self._layers[a] = nets
        return self._layers[a]

    def _clipped(self, a: int, mode: str) -> list[torch.Tensor]:
        """The parts of ``grad[:a]`` whose rows ``ppo.grad_clip`` clips each on its own:
        the actor's and the critic's (``separate``: the critic's gradient cannot shrink
        the actor's), or the whole row (``joint``)."""
        if (a, mode) not in self._layers:
            grad = self.grad[:a]
            parts = [grad[:, : self.actor_size], grad[:, self.actor_size :]]
            self._layers[a, mode] = parts if mode == "separate" else [grad]
        return self._layers[a, mode]

    # -- the loss's gradient ----------------------------------------------------
    @torch.no_grad()
    def gradients(
        self, a: int, data: dict[str, torch.Tensor], cfg: PPOConfig, ent_coef: float
    ) -> torch.Tensor:
        """``minibatch_loss``'s gradient for each of the first ``a`` policies on one
        minibatch ``data`` [a, mb, ...] (``train_batch``'s columns), into ``grad[:a]``;
        returns the terms [a, 5] (``TERMS``)."""
        inputs = _inputs({col: t.unsqueeze(1) for col, t in data.items()}, cfg)
        kept = self._step(a, {col: t[:, 0] for col, t in inputs.items()}, cfg, ent_coef)
        return _terms(inputs, [kept], [1] * a, cfg)

    def _step(self, a: int, data: dict[str, torch.Tensor], cfg: PPOConfig, ent_coef: float):
        """The loss's gradient for the first ``a`` policies on ``data`` [a, mb, ...]
        (``_inputs``' columns) into ``grad[:a]``. Returns what the update's statistics
        need of this minibatch (``_terms``): the log-probs [a, mb, K], the entropy
        [a, mb] (or [a, 1] where it does not depend on the sample) and the values
        [a, mb].

        The networks' passes are written out (``_forward``, ``_backward``: per layer the
        products autograd would do, without its graph), and so is the loss's gradient with
        respect to the networks' outputs (``ppo_loss.surrogate_grad``, ``value_grad``, the
        heads' chain rules). The equivalence tests hold it to autograd's."""
        nets = self._nets(a)
        out, actor_inputs = _forward(data[C.OBS], nets["actor_fwd"])
        values, critic_inputs = _forward(data[C.CRITIC_OBS], nets["critic_fwd"])
        if self.discrete:
            logp, entropy, head_grad = _categorical(out, data[C.ACTIONS])
        else:
            logp, entropy, head_grad = _gaussian(out, nets["log_std"], data[C.ACTIONS])
        d_logp = surrogate_grad(logp, data[OLD], data[C.ADVANTAGES], cfg.eps(), cfg.ratio_mode)
        d_out, d_log_std = head_grad(d_logp, ent_coef)
        if cfg.bound_coef and not self.discrete:
            d_out += bound_grad(out, self.low, self.high, cfg.bound_coef)
        values = values.squeeze(-1)
        d_values = value_grad(values, data[C.RETURNS], cfg.vf_coef).unsqueeze(-1)
        _backward(d_out, nets["actor"], actor_inputs, nets["actor_grads"])
        _backward(d_values, nets["critic"], critic_inputs, nets["critic_grads"])
        if d_log_std is not None:
            nets["log_std_grad"].copy_(d_log_std)
        return logp, entropy, values

    # -- the epochs -------------------------------------------------------------
    @torch.no_grad()
    def train(
        self,
        batches: list[dict[str, torch.Tensor]],
        orders: list[list[np.ndarray]],
        cfg: PPOConfig,
        ent_coef: float,
        split: bool = False,
    ) -> list[dict[str, float]]:
        """``cfg.epochs`` passes over each policy's batch, in the minibatches of its
        permutations ``orders``; each policy's statistics as ``train_batch`` gives them
        (with ``split``, the ratio statistics of own and borrowed steps apart, computed
        after the epochs from the log-probs the steps kept)."""
        mb = min(cfg.minibatch_size, int(batches[0][C.OBS].shape[0]))
        steps = [len(order) * (len(order[0]) // mb) for order in orders]
        assert steps == sorted(steps, reverse=True), "the policies with most steps first"
        columns = (*TRAINED, C.BORROWED) if split else TRAINED
        if WEIGHT in batches[0]:
            columns = (*columns, WEIGHT)
        data = _inputs(_schedule(batches, orders, mb, max(steps), columns), cfg)
        per_step = {col: t.unbind(1) for col, t in data.items()}
        kept = []
        for k in range(max(steps)):
            a = sum(s > k for s in steps)  # Adam steps the first a rows only
            step = {col: t[k] if a == len(steps) else t[k][:a] for col, t in per_step.items()}
            kept.append(self._step(a, step, cfg, ent_coef))
            for part in self._clipped(a, cfg.grad_clip):
                _clip_rows(part, cfg.max_grad_norm)
            self._adam(a)
        means = _terms(data, kept, steps, cfg).tolist()
        stats = []
        for p, (batch, mean) in enumerate(zip(batches, means, strict=True)):
            out = dict(zip(TERMS, mean, strict=True))
            out["explained_variance"] = explained_variance(
                batch[C.VALUES].cpu().numpy(), batch[C.RETURNS].cpu().numpy()
            )
            out["samples"] = float(batch[C.OBS].shape[0])
            if split:
                n = steps[p]
                logp = torch.stack([step[0][p] for step in kept[:n]]) if n else data[C.LOGP][p, :0]
                out.update(
                    diagnostics.ratio_stats(
                        logp,
                        data[C.LOGP][p, :n],
                        data[C.BORROWED][p, :n],
                        cfg.eps(),
                        cfg.ratio_mode,
                    )
                )
            stats.append(out)
        return stats

    def _adam(self, a: int) -> None:
        """``torch.optim.Adam(fused=True).step()`` of the first ``a`` rows, without its
        per-call bookkeeping: the same two kernels (the step counts, then the fused update)
        on the same tensors."""
        steps = self.steps[:a]
        torch._foreach_add_(steps, 1)
        torch._fused_adam_(
            self.rows[:a],
            self.grad_rows[:a],
            self.exp_avg[:a],
            self.exp_avg_sq[:a],
            [],
            steps,
            amsgrad=False,
            lr=self.lr,
            beta1=self.beta1,
            beta2=self.beta2,
            weight_decay=0.0,
            eps=self.eps,
            maximize=False,
            grad_scale=None,
            found_inf=None,
        )

    def write_back(self) -> None:
        """The stacked parameters and Adam state into each policy's modules and optimiser."""
        with torch.no_grad():
            for p, (actor, critic, optim) in enumerate(
                zip(self.actors, self.critics, self.optims, strict=True)
            ):
                step = float(self.steps[p])
                for param, value, m, v in zip(
                    _params(actor, critic),
                    self.split(self.rows[p]),
                    self.split(self.exp_avg[p]),
                    self.split(self.exp_avg_sq[p]),
                    strict=True,
                ):
                    param.copy_(value)
                    optim.state[param] = {
                        "step": torch.tensor(step, dtype=torch.float32),
                        "exp_avg": m.clone(),
                        "exp_avg_sq": v.clone(),
                    }


# -- the pieces, on stacked tensors ---------------------------------------------------
def _params(actor: Actor, critic: Critic) -> list[torch.nn.Parameter]:
    return [*actor.parameters(), *critic.parameters()]


def _row(tensors) -> torch.Tensor:
    return torch.cat([t.detach().reshape(-1) for t in tensors])


def _adam_row(optim, params, row: torch.Tensor) -> dict[str, torch.Tensor]:
    """The plain optimiser's state of ``params`` (all stepped together) as one row's."""
    states = [optim.state.get(p, {}) for p in params]
    if not states[0]:  # never stepped
        return {
            "step": torch.zeros((), dtype=torch.float32, device=row.device),
            "exp_avg": torch.zeros_like(row, memory_format=torch.contiguous_format),
            "exp_avg_sq": torch.zeros_like(row, memory_format=torch.contiguous_format),
        }
    return {
        "step": torch.tensor(float(states[0]["step"]), dtype=torch.float32, device=row.device),
        "exp_avg": _row(s["exp_avg"] for s in states),
        "exp_avg_sq": _row(s["exp_avg_sq"] for s in states),
    }


def _schedule(
    batches, orders, mb: int, steps: int, columns: tuple[str, ...] = TRAINED
) -> dict[str, torch.Tensor]:
    """Each of ``columns`` as [P, steps, mb, ...]: ``[p, k]`` is policy p's k-th minibatch
    (epoch by epoch, ``range(0, n - mb + 1, mb)`` of each permutation, as ``train_batch``),
    gathered straight into place; past a policy's last step, rows left unset (never read)."""
    data = {}
    for col in columns:
        first = batches[0][col]
        data[col] = first.new_empty((len(batches), steps, mb, *first.shape[1:]))
    for p, (batch, order) in enumerate(zip(batches, orders, strict=True)):
        per_epoch = len(order[0]) // mb
        idx = np.concatenate([perm[: per_epoch * mb] for perm in order])
        idx = torch.as_tensor(idx, device=batch[C.OBS].device)
        for col in columns:
            out = data[col][p, : len(idx) // mb].view(-1, *data[col].shape[3:])
            torch.index_select(batch[col], 0, idx, out=out)
    return data


def _inputs(data: dict[str, torch.Tensor], cfg: PPOConfig) -> dict[str, torch.Tensor]:
    """``_schedule``'s columns [P, S, mb, ...] as the steps read them, with what depends
    on the data alone computed once for all steps: the advantages normalised per
    minibatch and weighted (``minibatch_loss``'s), ``OLD`` (``surrogate_old``)."""
    out = dict(data)
    adv = data[C.ADVANTAGES]
    if cfg.norm_adv and adv.shape[-1] > 1:
        out[C.ADVANTAGES] = (adv - adv.mean(-1, keepdim=True)) / (adv.std(-1, keepdim=True) + 1e-8)
    if WEIGHT in data:  # a fixed weight of each step's surrogate (V-trace's rho)
        out[C.ADVANTAGES] = out[C.ADVANTAGES] * data[WEIGHT]
    out[OLD] = surrogate_old(data[C.LOGP], cfg.ratio_mode)
    return out


def _terms(data: dict[str, torch.Tensor], kept: list, steps: list[int], cfg: PPOConfig):
    """Each policy's ``TERMS`` [P, 5], the means over its steps of ``minibatch_loss``'s
    terms, from what ``_step`` kept of each (``kept[k]``: log-probs, entropy and values
    of the policies still training at step k, a prefix), evaluated with the plain loop's
    functions (``surrogate_loss``, ``value_loss``) on all of a policy's steps at once."""
    rows = []
    for p, n in enumerate(steps):
        logp, entropy, values = (torch.stack([step[i][p] for step in kept[:n]]) for i in range(3))
        pg_loss, pg_stats = surrogate_loss(
            logp, data[C.LOGP][p, :n], data[C.ADVANTAGES][p, :n], cfg.eps(), cfg.ratio_mode
        )
        v_loss = value_loss(values, data[C.RETURNS][p, :n])
        terms = (pg_loss, v_loss, entropy.mean(-1), pg_stats["approx_kl"], pg_stats["clipfrac"])
        rows.append(torch.stack(terms, -1).mean(0))
    return torch.stack(rows)


def _forward_layers(layers: list[torch.Tensor]) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Stacked weights [a, out, in] and biases [a, out] (``layers`` alternating) as
    ``_forward`` multiplies them: (bias [a, 1, out], weight transposed [a, in, out]) for
    the hidden layers, (bias [a, out, 1], weight) for the last."""
    pairs = [(layers[i + 1], layers[i]) for i in range(0, len(layers), 2)]
    hidden = [(bias.unsqueeze(1), weight.mT) for bias, weight in pairs[:-1]]
    bias, weight = pairs[-1]
    return [*hidden, (bias.unsqueeze(-1), weight)]


def _forward(x: torch.Tensor, layers: list[tuple[torch.Tensor, torch.Tensor]]):
    """``networks.mlp`` with stacked layers (``_forward_layers``) on x [a, B, in], tanh
    after every layer but the last: the output and each layer's input (the tanh outputs,
    which its derivative needs).

    The last layer has few outputs (the actions' parameters, one value); its product is
    taken as W x^T, [a, out, B], and returned transposed (a view): on CPU that is about a
    quarter of the time of x W^T for so few columns."""
    inputs = []
    *hidden, (bias, weight) = layers
    for bias_row, weight_t in hidden:
        inputs.append(x)
        x = torch.baddbmm(bias_row, x, weight_t).tanh_()
    inputs.append(x)
    return torch.baddbmm(bias, weight, x.mT).mT, inputs


def _backward(
    d_out: torch.Tensor,
    layers: list[torch.Tensor],
    inputs: list[torch.Tensor],
    grads: list[torch.Tensor],
) -> None:
    """The gradients of ``_forward``'s weights and biases into ``grads`` (the same layout
    as ``layers``) from the output's gradient ``d_out`` [a, B, out]: per layer the
    weight's product, the bias's sum and, but at the first layer, the input's product
    through tanh's derivative."""
    g = d_out
    for j in reversed(range(len(inputs))):
        torch.bmm(g.mT, inputs[j], out=grads[2 * j])
        torch.sum(g, 1, out=grads[2 * j + 1])
        if j:
            g = torch.ops.aten.tanh_backward(torch.bmm(g, layers[2 * j]), inputs[j])


def _gaussian(mean: torch.Tensor, log_std: torch.Tensor, actions: torch.Tensor):
    """``Actor.log_prob`` of the diagonal Gaussian, stacked: logp [a, B, K], entropy
    [a, 1] (the same for every sample; ``torch.distributions.Normal``'s formulas, the
    log-std clamped as there), and the chain rule from d loss / d logp (and the entropy's
    coefficient) to the mean's and the log-std's gradients."""
    clamped = log_std.clamp(-5.0, 2.0)
    ls = clamped.unsqueeze(1)
    std = ls.exp()
    z = (actions - mean) / std
    zz = z * z
    logp = -0.5 * zz - ls - LOG_SQRT_2PI
    entropy = (0.5 + LOG_SQRT_2PI + ls).sum(-1)

    def head_grad(d_logp: torch.Tensor, ent_coef: float):
        # entropy: mean over the minibatch of a sum over K of the log-std, so 1 per entry
        d_ls = (d_logp * (zz - 1.0)).sum(1) - ent_coef
        return d_logp * z / std, d_ls * (clamped == log_std)

    return logp, entropy, head_grad


def _categorical(logits: torch.Tensor, actions: torch.Tensor):
    """``Actor.log_prob`` of the categorical, stacked: logp [a, B, 1], entropy [a, B], and
    the chain rule from d loss / d logp (and the entropy's coefficient) to the logits'
    gradient."""
    logp_all = torch.log_softmax(logits, -1)
    index = actions.long().unsqueeze(-1)
    logp = logp_all.gather(-1, index)
    p = logp_all.exp()
    entropy = -(p * logp_all).sum(-1)

    def head_grad(d_logp: torch.Tensor, ent_coef: float):
        # log_softmax: onehot - p; entropy H = -sum p log p: dH/dz = -p (log p + H)
        d = p * (logp_all + entropy.unsqueeze(-1)) * (ent_coef / logits.shape[1])
        d -= p * d_logp
        return d.scatter_add_(-1, index, d_logp), None

    return logp, entropy, head_grad


def _clip_rows(grad: torch.Tensor, max_norm: float) -> None:
    """``clip_grad_norm_`` of each row of ``grad`` [a, D] on its own, in place."""
    norm = torch.linalg.vector_norm(grad, dim=1, keepdim=True)
    grad.mul_(norm.add_(1e-6).reciprocal_().mul_(max_norm).clamp_(max=1.0))
