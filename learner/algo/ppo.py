"""MPO and its PPO baseline: one actor-critic per policy, trained with PPO on the
trajectories the selector chose (paper Sec. 4.2-4.3).

``mpo`` = centralised critic + selector; ``ippo`` = local critic, no selector.
The update, per policy: values of every chosen trajectory with the policy's own
critic, GAE (or, for borrowed trajectories with ``selector.borrowed_weight`` "vtrace",
V-trace), the low-probability filter on borrowed steps, then ``epochs``
passes of shuffled minibatches of the clipped surrogate, value loss and entropy
bonus, with one gradient-norm clip. With ``ppo.fast_update`` the epochs of the policies of
one architecture run together, their networks stacked (``ppo_fast``), at the same math.
With ``selector.mode`` "sil" the PPO batch holds own trajectories only, and self-imitation
steps on the effective ones, own and borrowed, follow the epochs (``sil``, ``train_sil``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from learner.algo import diagnostics
from learner.algo.gae import gae
from learner.algo.networks import Actor, Critic
from learner.algo.ppo_fast import train_stacked
from learner.algo.ppo_loss import (
    LEARNER_LOGP,
    LOG_RHO,
    WEIGHT,
    bound_loss,
    explained_variance,
    surrogate_loss,
    value_loss,
)
from learner.algo.selector import PLAIN, Selected, own_effective_weights, select, snapshot_donors
from learner.algo.sil import SIL_KEYS, sil_loss
from learner.algo.vtrace import vtrace
from learner.contract import columns as C
from learner.contract.config import PPOConfig, SelectorConfig
from learner.contract.episode import Episode, critic_obs, local_obs
from learner.contract.inference import ActorWeights
from learner.contract.mapping import PolicyMapping, PolicySpec

# the trainers' statistics logged with the selector's (``<pid>/selector/<name>``)
SELECTOR_KEYS = diagnostics.RATIO_KEYS | SIL_KEYS


class PPOAlgorithm:
    def __init__(
        self,
        specs: dict[str, PolicySpec],
        mapping: PolicyMapping,
        cfg: PPOConfig,
        selector: SelectorConfig,
        seed: int = 0,
        device: str = "cpu",
    ):
        self.name = "ppo"
        self.specs = specs
        self.mapping = mapping
        self.cfg = cfg
        self.selector_cfg = selector
        self.device = torch.device(device)
        self.version = 0
        self.rng = np.random.default_rng(seed)
        torch.manual_seed(seed)
        self.actors: dict[str, Actor] = {}
        self.critics: dict[str, Critic] = {}
        self.optims: dict[str, torch.optim.Optimizer] = {}
        for pid, spec in specs.items():
            actor = Actor(spec, cfg.hidden, cfg.layers, cfg.init_log_std).to(self.device)
            in_dim = spec.critic_dim if cfg.critic == "central" else spec.obs_dim
            critic = Critic(in_dim, cfg.hidden, cfg.layers).to(self.device)
            self.actors[pid], self.critics[pid] = actor, critic
            params = [*actor.parameters(), *critic.parameters()]
            self.optims[pid] = torch.optim.Adam(params, lr=cfg.lr, eps=1e-5)
        self.kinds = {pid: spec.kind for pid, spec in specs.items()}
        # trains a round's batches in place of the loops below: (batches, lr, ent_coef) ->
        # statistics per policy (the learner's ranks, learner/service/ranks.py)
        self.trainer = None

    # -- acting ---------------------------------------------------------------
    def actor_weights(self) -> dict[str, ActorWeights]:
        return {pid: actor.export() for pid, actor in self.actors.items()}

    # -- learning -------------------------------------------------------------
    def update(self, episodes: list[Episode], progress: float = 0.0) -> dict[str, float]:
        batches, stats, imitated = self.round(episodes)
        left = max(1.0 - progress, 0.0)
        lr = self.cfg.lr * (left if self.cfg.lr_schedule == "linear" else 1.0)
        ent_coef = self.cfg.ent_coef * (left if self.cfg.ent_schedule == "linear" else 1.0)
        for pid in {*batches, *imitated}:
            for group in self.optims[pid].param_groups:
                group["lr"] = lr
        if self.trainer is not None:  # over several processes (data parallel)
            if imitated:
                raise RuntimeError(
                    "the data-parallel update has no self-imitation steps: "
                    "selector.mode 'sil' needs runtime.learner_ranks 1"
                )
            trained = self.trainer(batches, lr, ent_coef)
        elif self.cfg.fast_update:  # the same minibatches and math, the policies stacked
            trained = train_stacked(
                batches,
                self.actors,
                self.critics,
                self.optims,
                self.cfg,
                self.rng,
                ent_coef,
                split=True,
            )
        else:
            trained = {
                pid: self.train_batch(pid, b, ent_coef, split=True) for pid, b in batches.items()
            }
        for pid, batch in imitated.items():  # after the PPO epochs, on either path
            trained.setdefault(pid, {}).update(self.train_sil(pid, batch))
        for pid, out in trained.items():
            for key, value in out.items():
                section = "selector" if key in SELECTOR_KEYS else "losses"
                stats[f"{pid}/{section}/{key}"] = value
            stats[f"{pid}/charts/learning_rate"] = lr
            stats[f"{pid}/charts/ent_coef"] = ent_coef
        self.version += 1
        return stats

    def batches(
        self, episodes: list[Episode]
    ) -> tuple[dict[str, dict[str, torch.Tensor]], dict[str, float]]:
        """The round's training batch of each policy (the selector's choice, with advantages
        and returns, unlikely borrowed steps dropped) and the selector's counts, with what
        the batch says of own and borrowed steps apart (``diagnostics.batch_stats``)."""
        batches, stats, _ = self.round(episodes)
        return batches, stats

    def round(
        self, episodes: list[Episode]
    ) -> tuple[dict[str, dict[str, torch.Tensor]], dict[str, float], dict]:
        """``batches``, and with ``selector.mode`` "sil" the self-imitation batch of each
        policy (its effective trajectories, own and borrowed, with their discounted returns):
        then the PPO batches hold own trajectories only, and the selector's borrowed counts
        are the self-imitation's."""
        donors = snapshot_donors(episodes, self.kinds)
        chosen, counts = select(episodes, self.kinds, self.selector_cfg, donors, self.version)
        imitated = {}
        if self.selector_cfg.mode == "sil":
            for pid, items in chosen.items():
                effective = [s for s in items if s.label != PLAIN]
                if effective:
                    imitated[pid] = self.batch(pid, effective, lam=1.0, sil=True)
                chosen[pid] = [s for s in items if not s.borrowed]
        batches = {}
        stats: dict[str, float] = {}
        for pid, items in chosen.items():
            if items:
                batches[pid] = b = self.batch(pid, items)
                counts[pid].dropped_steps = self.drop_unlikely(pid, b)
                measured = diagnostics.batch_stats(
                    b[C.ADVANTAGES],
                    b[C.VALUES],
                    b[C.RETURNS],
                    b[LOG_RHO],
                    b[C.BORROWED],
                    self.cfg.eps(),
                )
            else:
                measured = diagnostics.empty_batch_stats()
            stats.update({f"{pid}/selector/{key}": value for key, value in measured.items()})
        for pid, n in counts.items():
            for key, value in n.as_dict().items():
                stats[f"{pid}/selector/{key}"] = float(value)
        return batches, stats, imitated

    def critic_input(self, episode: Episode, agent: str) -> np.ndarray:
        """The critic's input of ``agent`` over ``episode``, ``[T + 1, dim]``: central (own
        and every other observation) or local, as ``ppo.critic`` says."""
        if self.cfg.critic == "central":
            return critic_obs(episode, agent)
        return local_obs(episode, agent)

    @torch.no_grad()
    def batch(
        self, pid: str, items: list[Selected], lam: float | None = None, sil: bool = False
    ) -> dict[str, torch.Tensor]:
        """Concatenate the chosen trajectories with their advantages and returns (GAE with
        ``lam``, default ``ppo.gae_lambda``; 1: the discounted returns), and the learner's
        log-probs of their actions at the update's start (``LEARNER_LOGP``, ``LOG_RHO``).
        With ``selector.borrowed_weight`` "vtrace", a borrowed trajectory's advantages and
        returns are V-trace's (``vtrace``), its surrogate's old log-probs the learner's own
        and its weight (``WEIGHT``) V-trace's rho (so are own steps', with
        ``ppo.behaviour_correction`` "vtrace"); own steps weigh 1, or with
        ``selector.own_weight`` their effective ones more (``own_effective_weights``; with
        ``own_weight_on`` "advantage" their advantages instead of ``WEIGHT``).
        ``sil``: the self-imitation batch, whose returns stay the discounted ones."""
        cfg, sel, critic, dev = self.cfg, self.selector_cfg, self.critics[pid], self.device
        lam = cfg.gae_lambda if lam is None else lam
        trajs = [item.trajectory for item in items]
        obs = torch.as_tensor(np.concatenate([t.obs for t in trajs]), device=dev)
        actions = torch.as_tensor(np.concatenate([t.actions for t in trajs]), device=dev)
        behaviour = torch.as_tensor(np.concatenate([t.logp for t in trajs]), device=dev)
        learner_logp, _ = self.actors[pid].log_prob(obs, actions)
        log_rho = learner_logp.sum(-1) - behaviour.sum(-1)
        # self-imitation's batch keeps its discounted returns (SIL's R), whatever the weight
        vtraced = sel.borrowed_weight == "vtrace" and sel.mode == "borrow"
        own_vtraced = cfg.behaviour_correction == "vtrace" and not sil
        log_rhos = np.split(log_rho.cpu().numpy(), np.cumsum([len(t) for t in trajs])[:-1])
        cobs, adv, ret, val, weight = [], [], [], [], []
        for item, traj, lr in zip(items, trajs, log_rhos, strict=True):
            x = self.critic_input(item.episode, item.agent)
            v = critic(torch.as_tensor(x, device=dev)).cpu().numpy()
            terminated = not traj.bootstrap
            if (vtraced and item.borrowed) or (own_vtraced and not item.borrowed):
                a, r, w = vtrace(
                    traj.rewards,
                    v[:-1],
                    float(v[-1]),
                    terminated,
                    lr,
                    cfg.gamma,
                    lam,
                    sel.rho_bar,
                    sel.c_bar,
                )
            else:
                a, r = gae(
                    traj.rewards,
                    v[:-1],
                    float(v[-1]),
                    terminated=terminated,
                    gamma=cfg.gamma,
                    lam=lam,
                )
                w = np.ones(len(traj), np.float32)
            cobs.append(x[:-1])
            adv.append(a)
            ret.append(r)
            val.append(v[:-1])
            weight.append(w)
        borrowed = torch.as_tensor(
            np.concatenate([np.full(len(i.trajectory), i.borrowed) for i in items]), device=dev
        )
        batch = {
            C.OBS: obs,
            C.CRITIC_OBS: torch.as_tensor(np.concatenate(cobs), device=dev),
            C.ACTIONS: actions,
            C.LOGP: behaviour,
            C.ADVANTAGES: torch.as_tensor(np.concatenate(adv), device=dev),
            C.RETURNS: torch.as_tensor(np.concatenate(ret), device=dev),
            C.VALUES: torch.as_tensor(np.concatenate(val), device=dev),
            C.BORROWED: borrowed,
            LEARNER_LOGP: learner_logp,
            LOG_RHO: log_rho,
        }
        # the surrogate of a V-traced step: on-policy style (against the learner), times rho
        corrected = (borrowed & vtraced) | (~borrowed & own_vtraced)
        batch[C.LOGP] = torch.where(corrected.unsqueeze(-1), learner_logp, behaviour)
        own_weighted = sel.enabled and sel.own_weight != 1.0
        on_surrogate = own_weighted and sel.own_weight_on == "surrogate"
        if on_surrogate:
            weight = own_effective_weights(items, weight, sel.own_weight)
        elif own_weighted:  # on the advantages, before the loss normalises them
            ones = [np.ones(len(t), np.float32) for t in trajs]
            factors = np.concatenate(own_effective_weights(items, ones, sel.own_weight))
            batch[C.ADVANTAGES] = batch[C.ADVANTAGES] * torch.as_tensor(factors, device=dev)
        if vtraced or own_vtraced or on_surrogate:
            batch[WEIGHT] = torch.as_tensor(np.concatenate(weight), device=dev)
        return batch

    @torch.no_grad()
    def drop_unlikely(self, pid: str, batch: dict[str, torch.Tensor]) -> int:
        """Ratio mode: drop borrowed steps whose action the learning policy gives
        a probability below ``min_prob`` (their ratio would explode). Returns the count."""
        if self.cfg.ratio_mode != "ratio" or not bool(batch[C.BORROWED].any()):
            return 0
        logp = batch[LEARNER_LOGP]
        unlikely = batch[C.BORROWED] & (logp.sum(-1) < np.log(self.selector_cfg.min_prob))
        keep = ~unlikely
        for key in batch:
            batch[key] = batch[key][keep]
        return int(unlikely.sum())

    def train_batch(
        self,
        pid: str,
        batch: dict[str, torch.Tensor],
        ent_coef: float | None = None,
        split: bool = False,
    ) -> dict[str, float]:
        """The PPO epochs over one policy's batch (entropy weight ``ent_coef``, default the
        config's); the mean losses and statistics, with ``split`` also the ratio statistics
        of own and borrowed steps apart (``diagnostics.ratio_stats``)."""
        cfg = self.cfg
        ent_coef = cfg.ent_coef if ent_coef is None else ent_coef
        n = int(batch[C.OBS].shape[0])
        mb = min(cfg.minibatch_size, n)
        sums: dict[str, float] = {}
        steps = 0
        kept: list[torch.Tensor] | None = [] if split else None
        indices = []
        for _ in range(cfg.epochs):
            order = torch.as_tensor(self.rng.permutation(n), device=self.device)
            for start in range(0, n - mb + 1, mb):
                idx = order[start : start + mb]
                indices.append(idx)
                loss, terms = self.minibatch_loss(pid, batch, idx, ent_coef, kept)
                self.descend(pid, loss)
                for key, value in terms.items():
                    sums[key] = sums.get(key, 0.0) + float(value.detach())
                steps += 1
        out = {key: value / max(steps, 1) for key, value in sums.items()}
        out["explained_variance"] = explained_variance(
            batch[C.VALUES].cpu().numpy(), batch[C.RETURNS].cpu().numpy()
        )
        out["samples"] = float(n)
        if kept is not None:
            idx = torch.cat(indices) if indices else batch[C.OBS].new_zeros(0, dtype=torch.long)
            logp = torch.cat(kept) if kept else batch[C.LOGP][idx]
            out.update(
                diagnostics.ratio_stats(
                    logp, batch[C.LOGP][idx], batch[C.BORROWED][idx], cfg.eps(), cfg.ratio_mode
                )
            )
        return out

    def descend(self, pid: str, loss: torch.Tensor) -> None:
        """One gradient step of policy ``pid`` on ``loss``: backward, the gradient-norm clip
        (``ppo.grad_clip``), Adam."""
        cfg, optim = self.cfg, self.optims[pid]
        optim.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip == "separate":  # the critic's gradient cannot shrink the actor's
            torch.nn.utils.clip_grad_norm_(self.actors[pid].parameters(), cfg.max_grad_norm)
            torch.nn.utils.clip_grad_norm_(self.critics[pid].parameters(), cfg.max_grad_norm)
        else:
            params = [p for g in optim.param_groups for p in g["params"]]
            torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
        optim.step()

    def train_sil(self, pid: str, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        """``selector.sil_epochs`` passes of shuffled minibatches (``ppo.minibatch_size``) of
        ``selector.sil_coef`` x the self-imitation loss (``sil.sil_loss``) over one policy's
        effective trajectories, each a gradient step as the PPO epochs'; the mean terms."""
        sel = self.selector_cfg
        n = int(batch[C.OBS].shape[0])
        mb = min(self.cfg.minibatch_size, n)
        sums: dict[str, float] = {}
        steps = 0
        for _ in range(sel.sil_epochs):
            order = torch.as_tensor(self.rng.permutation(n), device=self.device)
            for start in range(0, n - mb + 1, mb):
                idx = order[start : start + mb]
                logp, _ = self.actors[pid].log_prob(batch[C.OBS][idx], batch[C.ACTIONS][idx])
                values = self.critics[pid](batch[C.CRITIC_OBS][idx])
                loss, terms = sil_loss(logp, values, batch[C.RETURNS][idx], sel.sil_value_coef)
                self.descend(pid, sel.sil_coef * loss)
                for key, value in terms.items():
                    sums[key] = sums.get(key, 0.0) + float(value.detach())
                steps += 1
        out = {key: value / max(steps, 1) for key, value in sums.items()}
        out["sil_samples"] = float(n)
        return out

    def minibatch_loss(
        self,
        pid: str,
        batch: dict[str, torch.Tensor],
        idx: torch.Tensor,
        ent_coef: float,
        kept: list[torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The PPO loss of one minibatch ``idx`` of ``batch`` (clipped surrogate +
        ``vf_coef`` x value loss - ``ent_coef`` x entropy) and its terms, by CleanRL's names;
        the log-probs it computed appended to ``kept`` if given."""
        cfg = self.cfg
        adv = batch[C.ADVANTAGES][idx]
        if cfg.norm_adv and len(idx) > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        if WEIGHT in batch:  # a fixed weight of each step's surrogate (V-trace's rho)
            adv = adv * batch[WEIGHT][idx]
        actor = self.actors[pid]
        dist = actor.distribution(batch[C.OBS][idx])
        logp, entropy = actor.log_prob_of(dist, batch[C.ACTIONS][idx])
        if kept is not None:
            kept.append(logp.detach())
        pg_loss, pg_stats = surrogate_loss(logp, batch[C.LOGP][idx], adv, cfg.eps(), cfg.ratio_mode)
        v_loss = value_loss(self.critics[pid](batch[C.CRITIC_OBS][idx]), batch[C.RETURNS][idx])
        ent = entropy.mean()
        loss = pg_loss + cfg.vf_coef * v_loss - ent_coef * ent
        if cfg.bound_coef and not actor.discrete:  # not a statistic: policy_loss stays PPO's
            loss = loss + cfg.bound_coef * bound_loss(dist.mean, actor.low, actor.high)
        return loss, {"policy_loss": pg_loss, "value_loss": v_loss, "entropy": ent, **pg_stats}

    # -- checkpoints ----------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "version": self.version,
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "actors": {pid: a.state_dict() for pid, a in self.actors.items()},
            "critics": {pid: c.state_dict() for pid, c in self.critics.items()},
            "optims": {pid: o.state_dict() for pid, o in self.optims.items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.version = int(state["version"])
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        for pid in self.actors:
            self.actors[pid].load_state_dict(state["actors"][pid])
            self.critics[pid].load_state_dict(state["critics"][pid])
            self.optims[pid].load_state_dict(state["optims"][pid])
