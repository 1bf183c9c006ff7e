"""The MADDPG baseline (Lowe et al. 2017, "Multi-Agent Actor-Critic for Mixed
Cooperative-Competitive Environments"), as the paper compares against (SPEC section 1).

Per policy: a deterministic actor mu on the agent's own observation, and one
centralised Q-critic taking every observation and every action of the scene,
in ``critic_order`` relative to the agent (own first, then the others in the env's
order); Discrete actions enter the critic one-hot. Target copies of both follow
by Polyak averaging (``tau``). Off-policy: each agent-step of a round becomes a
joint transition in its policy's replay buffer, and each update samples it.

The losses, per policy p and a sampled batch (Lowe et al., Eqs. 5-6):

    y          = r + gamma * (1 - terminated) * Q'_p(o', a'_1 .. a'_N),  a'_j = mu'_j(o'_j)
    critic     = mean (Q_p(o, a_1 .. a_N) - y)^2
    actor      = -mean Q_p(o, mu_p(o_own), a_others from the buffer)

Truncated steps bootstrap (only ``terminated`` zeroes the target). An agent that
has already left the episode contributes zero observations (``critic_obs``) and
a zero action.

Discrete actions, two choices (the paper only says "Gumbel-softmax"):

- the actor loss uses the *straight-through* Gumbel-softmax of temperature
  ``gumbel_tau`` (forward: a one-hot sample, backward: the soft sample's
  gradient). The critic learns from one-hot buffer actions (the env takes an
  integer), so a hard forward keeps its input on that distribution;
- target actions are the one-hot *argmax* of the target actor's logits: a
  deterministic target, as for Box actions (this is maddpg-pytorch's
  ``onehot_from_logits``).

Exploration happens in the scene runner: ``NumpyActor`` adds Gaussian noise to
Box actions (``noise_std``) and samples Discrete ones from the softmax. The
learning rates are constant (``progress`` is not used).
"""

from __future__ import annotations

import copy
from collections import defaultdict
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from learner.algo.networks import export_mlp, mlp
from learner.algo.replay import ReplayBuffer, joint_transitions
from learner.contract.config import MADDPGConfig
from learner.contract.episode import Episode
from learner.contract.inference import ActorWeights
from learner.contract.mapping import PolicyMapping, PolicySpec

# Weight of the squared pre-activation penalty in the actor loss (the original
# MADDPG code's ``p_reg``): keeps logits and pre-tanh outputs from running away.
ACTION_REG = 1e-3


def td_target(
    rewards: torch.Tensor, terminated: torch.Tensor, next_q: torch.Tensor, gamma: float
) -> torch.Tensor:
    """The critic's target ``y = r + gamma * (1 - terminated) * Q'(o', a')`` (Lowe et al.
    Eq. 6); truncated steps keep the bootstrap term."""
    return rewards + gamma * (1.0 - terminated.to(rewards.dtype)) * next_q


def gumbel_softmax_st(
    logits: torch.Tensor, tau: float, generator: torch.Generator | None = None
) -> torch.Tensor:
    """Straight-through Gumbel-softmax (Jang et al. 2017): a one-hot sample in the
    forward pass, the gradient of ``softmax((logits + g) / tau)`` in the backward."""
    u = torch.rand(logits.shape, generator=generator, device=logits.device, dtype=logits.dtype)
    gumbel = -torch.log(-torch.log(u + 1e-20) + 1e-20)
    soft = torch.softmax((logits + gumbel) / tau, dim=-1)
    hard = F.one_hot(soft.argmax(dim=-1), soft.shape[-1]).to(soft.dtype)
    return hard - soft.detach() + soft


class DeterministicActor(nn.Module):
    """mu(o): the agent's own observation in; Box: tanh squashed into the action
    bounds, Discrete: logits (one-hot argmax when acting deterministically)."""

    def __init__(self, spec: PolicySpec, hidden: int = 256, layers: int = 3):
        super().__init__()
        self.discrete = spec.discrete
        self.net = mlp(spec.obs_dim, hidden, spec.act_dim, layers, out_gain=0.01)
        if not self.discrete:
            low = np.asarray(spec.action_space.low, np.float32).reshape(-1)
            high = np.asarray(spec.action_space.high, np.float32).reshape(-1)
            if not (np.isfinite(low).all() and np.isfinite(high).all()):
                raise ValueError(
                    f"maddpg: policy {spec.policy_id!r} needs finite Box action bounds"
                )
            self.register_buffer("low", torch.as_tensor(low))
            self.register_buffer("high", torch.as_tensor(high))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The pre-activation output: logits (Discrete) or pre-tanh values (Box)."""
        return self.net(obs)

    def squash(self, out: torch.Tensor) -> torch.Tensor:
        """Box: ``low + (tanh(out) + 1) / 2 * (high - low)``, as ``NumpyActor`` does."""
        return self.low + (torch.tanh(out) + 1.0) * 0.5 * (self.high - self.low)

    def action(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic action in the critic's format (Discrete: one-hot argmax)."""
        out = self(obs)
        if self.discrete:
            return F.one_hot(out.argmax(dim=-1), out.shape[-1]).to(out.dtype)
        return self.squash(out)

    def train_action(
        self, out: torch.Tensor, tau: float, generator: torch.Generator | None
    ) -> torch.Tensor:
        """The differentiable action of the actor loss (Discrete: straight-through
        Gumbel-softmax)."""
        if self.discrete:
            return gumbel_softmax_st(out, tau, generator)
        return self.squash(out)

    def export(self, noise_std: float) -> ActorWeights:
        arrays = export_mlp(self.net)
        if self.discrete:
            return ActorWeights("categorical", arrays)
        arrays["low"] = self.low.detach().cpu().numpy().copy()
        arrays["high"] = self.high.detach().cpu().numpy().copy()
        arrays["noise_std"] = np.asarray(noise_std, dtype=np.float32)
        return ActorWeights("deterministic", arrays)


class MADDPG:
    """The MADDPG baseline behind the ``Algorithm`` contract (``learner.algo.factory``)."""

    name = "maddpg"

    def __init__(
        self,
        specs: dict[str, PolicySpec],
        mapping: PolicyMapping,
        cfg: MADDPGConfig,
        seed: int = 0,
        device: str = "cpu",
    ):
        self.specs = specs
        self.mapping = mapping
        self.cfg = cfg
        self.device = torch.device(device)
        self.version = 0
        self.policy_ids = list(specs)
        self._pid_index = {pid: i for i, pid in enumerate(self.policy_ids)}
        slots = len(mapping.agents)
        self.act_total = sum(specs[mapping.policy_for(a)].act_dim for a in mapping.agents)
        self.rng = np.random.default_rng(seed)
        self.gen = torch.Generator(device=self.device)
        self.gen.manual_seed(seed)
        self.actors: dict[str, DeterministicActor] = {}
        self.critics: dict[str, nn.Module] = {}
        with torch.random.fork_rng(devices=[]):  # seeded init, global RNG untouched
            torch.manual_seed(seed)
            for pid, spec in specs.items():
                self.actors[pid] = DeterministicActor(spec, cfg.hidden, cfg.layers)
                self.critics[pid] = mlp(spec.critic_dim + self.act_total, cfg.hidden, 1, cfg.layers)
        for nets in (self.actors, self.critics):
            for net in nets.values():
                net.to(self.device)
        self.target_actors = {pid: _frozen_copy(a) for pid, a in self.actors.items()}
        self.target_critics = {pid: _frozen_copy(c) for pid, c in self.critics.items()}
        self.actor_optims = {
            pid: torch.optim.Adam(a.parameters(), lr=cfg.actor_lr) for pid, a in self.actors.items()
        }
        self.critic_optims = {
            pid: torch.optim.Adam(c.parameters(), lr=cfg.critic_lr)
            for pid, c in self.critics.items()
        }
        self.buffers = {
            pid: ReplayBuffer(cfg.buffer_size, spec.critic_dim, self.act_total, slots)
            for pid, spec in specs.items()
        }

    # -- acting ---------------------------------------------------------------
    def actor_weights(self) -> dict[str, ActorWeights]:
        return {pid: a.export(self.cfg.noise_std) for pid, a in self.actors.items()}

    # -- learning -------------------------------------------------------------
    def store(self, episodes: list[Episode]) -> None:
        """Every agent-step of ``episodes``, as joint transitions, into its policy's buffer."""
        for episode in episodes:
            for agent in episode.agents:
                tr = joint_transitions(episode, agent, self.mapping, self.specs)
                if len(tr) == 0:
                    continue
                slot_policy = np.array([self._pid_index[p] for p in tr.slot_policies], np.int32)
                self.buffers[tr.slot_policies[0]].add(tr, slot_policy)

    def update(self, episodes: list[Episode], progress: float = 0.0) -> dict[str, float]:
        self.store(episodes)
        ready = [
            pid
            for pid in self.policy_ids
            if len(self.buffers[pid]) >= max(self.cfg.warmup_steps, 1)
        ]
        sums: dict[str, float] = defaultdict(float)
        for _ in range(self.cfg.updates_per_round if ready else 0):
            for pid in ready:
                for key, value in self._train_step(pid).items():
                    sums[f"{pid}/{key}"] += value
            for pid in ready:
                _polyak(self.target_actors[pid], self.actors[pid], self.cfg.tau)
                _polyak(self.target_critics[pid], self.critics[pid], self.cfg.tau)
        stats = {key: value / self.cfg.updates_per_round for key, value in sums.items()}
        if ready:
            self.version += 1
        for pid, buffer in self.buffers.items():
            stats[f"{pid}/buffer_size"] = float(len(buffer))
        stats["maddpg/buffer_size"] = float(sum(len(b) for b in self.buffers.values()))
        return stats

    def _train_step(self, pid: str) -> dict[str, float]:
        """One critic step and one actor step of policy ``pid`` on a sampled batch."""
        cfg, spec = self.cfg, self.specs[pid]
        batch = self.buffers[pid].sample(cfg.batch_size, self.rng)
        obs, next_obs, actions, rewards, terminated = (
            torch.as_tensor(batch[k], device=self.device)
            for k in ("obs", "next_obs", "actions", "rewards", "terminated")
        )
        with torch.no_grad():
            next_actions = self._target_actions(next_obs, batch["slot_policy"], batch["next_alive"])
            next_q = self.target_critics[pid](torch.cat([next_obs, next_actions], 1)).squeeze(-1)
            y = td_target(rewards, terminated, next_q, cfg.gamma)
        critic = self.critics[pid]
        q = critic(torch.cat([obs, actions], 1)).squeeze(-1)
        critic_loss = F.mse_loss(q, y)
        _step(self.critic_optims[pid], critic_loss, critic, cfg.max_grad_norm)

        actor = self.actors[pid]
        out = actor(obs[:, : spec.obs_dim])
        own = actor.train_action(out, cfg.gumbel_tau, self.gen)
        joint = torch.cat([obs, own, actions[:, spec.act_dim :]], 1)
        actor_loss = -critic(joint).mean() + ACTION_REG * out.pow(2).mean()
        _step(self.actor_optims[pid], actor_loss, actor, cfg.max_grad_norm)
        return {
            "losses/critic_loss": critic_loss.item(),
            "losses/actor_loss": actor_loss.item(),
            "q_mean": q.detach().mean().item(),
        }

    def _target_actions(
        self, next_obs: torch.Tensor, slot_policy: np.ndarray, next_alive: np.ndarray
    ) -> torch.Tensor:
        """a'_j = mu'_j(o'_j) for every slot j, by the target actor of the slot's
        policy; zeros for an agent gone by t + 1. Rows are grouped by their
        slot-policy layout, which fixes where each slot's obs and action lie."""
        out = torch.zeros(next_obs.shape[0], self.act_total, device=self.device)
        alive = torch.as_tensor(next_alive, device=self.device, dtype=out.dtype)
        layouts, inverse = np.unique(slot_policy, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        for g, layout in enumerate(layouts):
            rows = torch.as_tensor(np.flatnonzero(inverse == g), device=self.device)
            o_at = a_at = 0
            for k, index in enumerate(layout):
                pid = self.policy_ids[index]
                spec = self.specs[pid]
                act = self.target_actors[pid].action(next_obs[rows, o_at : o_at + spec.obs_dim])
                out[rows, a_at : a_at + spec.act_dim] = act * alive[rows, k : k + 1]
                o_at += spec.obs_dim
                a_at += spec.act_dim
        return out

    # -- checkpoints ----------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Networks, targets and optimisers (live tensors, as torch's own
        ``state_dict``: save or deep-copy it), buffers (copies), counters, RNGs."""
        return {
            "version": self.version,
            "rng": self.rng.bit_generator.state,
            "torch_gen": self.gen.get_state(),
            "actors": {p: m.state_dict() for p, m in self.actors.items()},
            "critics": {p: m.state_dict() for p, m in self.critics.items()},
            "target_actors": {p: m.state_dict() for p, m in self.target_actors.items()},
            "target_critics": {p: m.state_dict() for p, m in self.target_critics.items()},
            "actor_optims": {p: o.state_dict() for p, o in self.actor_optims.items()},
            "critic_optims": {p: o.state_dict() for p, o in self.critic_optims.items()},
            "buffers": {p: b.state_dict() for p, b in self.buffers.items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.version = int(state["version"])
        self.rng.bit_generator.state = state["rng"]
        self.gen.set_state(state["torch_gen"])
        for key in ("actors", "critics", "target_actors", "target_critics"):
            for pid, module in getattr(self, key).items():
                module.load_state_dict(state[key][pid])
        for key in ("actor_optims", "critic_optims"):
            for pid, optim in getattr(self, key).items():
                optim.load_state_dict(state[key][pid])
        for pid, buffer in self.buffers.items():
            buffer.load_state_dict(state["buffers"][pid])


def _frozen_copy(net: nn.Module) -> nn.Module:
    target = copy.deepcopy(net)
    for p in target.parameters():
        p.requires_grad_(False)
    return target


@torch.no_grad()
def _polyak(target: nn.Module, source: nn.Module, tau: float) -> None:
    """``target <- (1 - tau) * target + tau * source`` (Lowe et al., Alg. 1)."""
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        t.lerp_(s, tau)


def _step(optim: torch.optim.Optimizer, loss: torch.Tensor, net: nn.Module, max_norm: float):
    optim.zero_grad()
    loss.backward()
    if max_norm > 0:
        nn.utils.clip_grad_norm_(net.parameters(), max_norm)
    optim.step()
