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
  gradient as autograd would give it, written out (``ppo_loss.surrogate_loss_grad``,
  ``value_loss_grad``, and the heads' chain rules here; each policy's parameters get only
  its own loss's gradient);
- the gradient-norm clip per policy, actor and critic apart or jointly (``ppo.grad_clip``);
- Adam per policy with its own step count (torch's fused Adam kernel, a row per policy).

The parameters and Adam's moments are copied in from the policies' modules and optimisers
before the epochs and back after, so the plain path and checkpoints see the usual state.
The statistics are summed on the device and read once, at the end.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from learner.algo.networks import Actor, Critic
from learner.algo.ppo_loss import explained_variance, surrogate_loss_grad, value_loss_grad
from learner.contract import columns as C
from learner.contract.config import PPOConfig

LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
TERMS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac")  # train_batch's
TRAINED = (C.OBS, C.CRITIC_OBS, C.ACTIONS, C.LOGP, C.ADVANTAGES, C.RETURNS)


def train_stacked(
    batches: dict[str, dict[str, torch.Tensor]],
    actors: dict[str, Actor],
    critics: dict[str, Critic],
    optims: dict[str, torch.optim.Optimizer],
    cfg: PPOConfig,
    rng: np.random.Generator,
    ent_coef: float,
) -> dict[str, dict[str, float]]:
    """What ``train_batch(pid, batch, ent_coef)`` gives for each policy of ``batches`` in
    turn (statistics, parameters, Adam state, ``rng`` after), the policies of one
    architecture trained together."""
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
        stats = group.train([batches[p] for p in pids], [orders[p] for p in pids], cfg, ent_coef)
        group.write_back()
        out.update(zip(pids, stats, strict=True))
    return {pid: out[pid] for pid in batches}


def _signature(actor, critic, optim, batch, cfg: PPOConfig) -> tuple:
    """Policies with equal signatures can be stacked: the same shapes, head, minibatch size
    and Adam settings."""
    group = optim.param_groups[0]
    n = int(batch[C.OBS].shape[0])
    return (
        actor.discrete,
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
        self.shapes = [p.shape for p in _params(actors[0], critics[0])]
        self.sizes = [math.prod(s) for s in self.shapes]
        self.actor_size = sum(self.sizes[: self.n_actor])
        with torch.no_grad():
            self.flat = torch.stack(
                [_row(_params(a, c)) for a, c in zip(actors, critics, strict=True)]
            )
        self.grad = torch.zeros_like(self.flat)
        self._views: dict[int, tuple[list[torch.Tensor], list[torch.Tensor]]] = {}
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

    # -- the loss and its gradient ----------------------------------------------
    @torch.no_grad()
    def gradients(
        self, a: int, data: dict[str, torch.Tensor], cfg: PPOConfig, ent_coef: float
    ) -> torch.Tensor:
        """``minibatch_loss``'s gradient for each of the first ``a`` policies, on ``data``
        [a, mb, ...], into ``grad[:a]``; returns the terms [a, 5] (``TERMS``).

        The networks' passes are written out (``_forward``, ``_backward``: per layer the
        products autograd would do, without its graph), and so is the loss's gradient with
        respect to the networks' outputs (and the log-std): ``_loss``. No autograd graph
        is built."""
        params, grads = self.views(a)
        actor, critic = params[: self.n_actor], params[self.n_actor :]
        actor_grads, critic_grads = grads[: self.n_actor], grads[self.n_actor :]
        if not self.discrete:
            actor = [t for i, t in enumerate(actor) if i != self.log_std_at]
            log_std_grad = actor_grads[self.log_std_at]
            actor_grads = [t for i, t in enumerate(actor_grads) if i != self.log_std_at]
        out, actor_inputs = _forward(data[C.OBS], actor)
        values, critic_inputs = _forward(data[C.CRITIC_OBS], critic)
        log_std = None if self.discrete else params[self.log_std_at]
        terms, d_out, d_values, d_log_std = self._loss(out, values, log_std, data, cfg, ent_coef)
        _backward(d_out, actor, actor_inputs, actor_grads)
        _backward(d_values, critic, critic_inputs, critic_grads)
        if d_log_std is not None:
            log_std_grad.copy_(d_log_std)
        return terms

    def _loss(self, out, values, log_std, data, cfg: PPOConfig, ent_coef: float):
        """The terms [a, 5] of the losses and the losses' gradients with respect to the
        networks' outputs: the actor's ``out`` [a, mb, K] (logits or means), the critic's
        ``values`` [a, mb, 1] and, for the Gaussian, ``log_std`` [a, K] (else ``None``).
        The loss is ``minibatch_loss``'s, differentiated by hand (``ppo_loss``'s
        ``*_grad``); the equivalence tests hold it to autograd's."""
        adv = data[C.ADVANTAGES]
        if cfg.norm_adv and adv.shape[-1] > 1:
            adv = (adv - adv.mean(-1, keepdim=True)) / (adv.std(-1, keepdim=True) + 1e-8)
        if self.discrete:
            logp, entropy, head_grad = _categorical(out, data[C.ACTIONS])
        else:
            logp, entropy, head_grad = _gaussian(out, log_std, data[C.ACTIONS])
        pg_loss, pg_stats, d_logp = surrogate_loss_grad(
            logp, data[C.LOGP], adv, cfg.eps(), cfg.ratio_mode
        )
        v_loss, d_values = value_loss_grad(values.squeeze(-1), data[C.RETURNS])
        ent = entropy.mean(-1)
        terms = [pg_loss, v_loss, ent, pg_stats["approx_kl"], pg_stats["clipfrac"]]
        d_out, d_log_std = head_grad(d_logp, ent_coef)
        return torch.stack(terms, -1), d_out, (cfg.vf_coef * d_values).unsqueeze(-1), d_log_std

    # -- the epochs -------------------------------------------------------------
    def train(
        self,
        batches: list[dict[str, torch.Tensor]],
        orders: list[list[np.ndarray]],
        cfg: PPOConfig,
        ent_coef: float,
    ) -> list[dict[str, float]]:
        """``cfg.epochs`` passes over each policy's batch, in the minibatches of its
        permutations ``orders``; each policy's statistics as ``train_batch`` gives them."""
        mb = min(cfg.minibatch_size, int(batches[0][C.OBS].shape[0]))
        steps = [len(order) * (len(order[0]) // mb) for order in orders]
        assert steps == sorted(steps, reverse=True), "the policies with most steps first"
        data = _schedule(batches, orders, mb, max(steps))
        sums = torch.zeros(len(steps), len(TERMS), device=self.flat.device)
        for k in range(max(steps)):
            a = sum(s > k for s in steps)  # Adam steps the first a rows only
            terms = self.gradients(a, {c: d[k, :a] for c, d in data.items()}, cfg, ent_coef)
            grad = self.grad[:a]
            if cfg.grad_clip == "separate":  # the critic's gradient cannot shrink the actor's
                _clip_rows(grad[:, : self.actor_size], cfg.max_grad_norm)
                _clip_rows(grad[:, self.actor_size :], cfg.max_grad_norm)
            else:
                _clip_rows(grad, cfg.max_grad_norm)
            self._adam(a)
            sums[:a] += terms
        means = (sums / torch.tensor(steps, device=sums.device).unsqueeze(-1)).tolist()
        stats = []
        for batch, mean in zip(batches, means, strict=True):
            out = dict(zip(TERMS, mean, strict=True))
            out["explained_variance"] = explained_variance(
                batch[C.VALUES].cpu().numpy(), batch[C.RETURNS].cpu().numpy()
            )
            out["samples"] = float(batch[C.OBS].shape[0])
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


def _schedule(batches, orders, mb: int, steps: int) -> dict[str, torch.Tensor]:
    """Each trained column as [steps, P, mb, ...]: ``[k, p]`` is policy p's k-th minibatch
    (epoch by epoch, ``range(0, n - mb + 1, mb)`` of each permutation, as ``train_batch``);
    past a policy's last step, zeros that are never read."""
    data = {}
    for col in TRAINED:
        first = batches[0][col]
        data[col] = first.new_zeros((steps, len(batches), mb, *first.shape[1:]))
    for p, (batch, order) in enumerate(zip(batches, orders, strict=True)):
        per_epoch = len(order[0]) // mb
        idx = np.concatenate([perm[: per_epoch * mb] for perm in order])
        idx = torch.as_tensor(idx, device=batch[C.OBS].device).view(-1, mb)
        for col in TRAINED:
            data[col][: len(idx), p] = batch[col][idx]
    return data


def _forward(x: torch.Tensor, layers: list[torch.Tensor]):
    """``networks.mlp`` with stacked weights [a, out, in] and biases [a, out] (``layers``
    alternating) on x [a, B, in], tanh after every layer but the last: the output and
    each layer's input (the tanh outputs, which its derivative needs)."""
    inputs = []
    last = len(layers) - 2
    for i in range(0, len(layers), 2):
        inputs.append(x)
        x = torch.baddbmm(layers[i + 1].unsqueeze(1), x, layers[i].transpose(1, 2))
        if i < last:
            x = x.tanh_()
    return x, inputs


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
        torch.bmm(g.transpose(1, 2), inputs[j], out=grads[2 * j])
        torch.sum(g, 1, out=grads[2 * j + 1])
        if j:
            g = torch.ops.aten.tanh_backward(torch.bmm(g, layers[2 * j]), inputs[j])


def _gaussian(mean: torch.Tensor, log_std: torch.Tensor, actions: torch.Tensor):
    """``Actor.log_prob`` of the diagonal Gaussian, stacked: logp [a, B, K], entropy [a, B]
    (``torch.distributions.Normal``'s formulas, the log-std clamped as there), and the
    chain rule from d loss / d logp (and the entropy's coefficient) to the mean's and the
    log-std's gradients."""
    clamped = log_std.clamp(-5.0, 2.0)
    ls = clamped.unsqueeze(1)
    std = ls.exp()
    z = (actions - mean) / std
    logp = -0.5 * z * z - ls - LOG_SQRT_2PI
    entropy = (0.5 + LOG_SQRT_2PI + ls).sum(-1).expand(mean.shape[:-1])
    unbound = (log_std >= -5.0) & (log_std <= 2.0)

    def head_grad(d_logp: torch.Tensor, ent_coef: float):
        # entropy: mean over the minibatch of a sum over K of the log-std, so 1 per entry
        d_ls = (d_logp * (z * z - 1.0)).sum(1) - ent_coef
        return d_logp * z / std, d_ls * unbound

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
    grad.mul_((max_norm / (norm + 1e-6)).clamp(max=1.0))
