"""Actor and critic networks: three hidden layers each (paper Sec. 4.2).

Box actions use a diagonal Gaussian with a state-independent log-std. The
Gaussian is not squashed: the sampled action goes to the env as it is and the
env clips it to its bounds (as CleanRL and most PPO code do); the log-prob is
that of the unclipped sample, so the PPO ratio stays exact. Discrete actions use
a categorical over logits.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical, Normal

from learner.contract.inference import ActorWeights
from learner.contract.mapping import PolicySpec


def mlp(in_dim: int, hidden: int, out_dim: int, layers: int = 3, out_gain: float = 1.0):
    """``layers`` hidden tanh layers of width ``hidden``, orthogonal init (CleanRL)."""
    mods: list[nn.Module] = []
    dim = in_dim
    for _ in range(layers):
        lin = nn.Linear(dim, hidden)
        nn.init.orthogonal_(lin.weight, math.sqrt(2))
        nn.init.zeros_(lin.bias)
        mods += [lin, nn.Tanh()]
        dim = hidden
    out = nn.Linear(dim, out_dim)
    nn.init.orthogonal_(out.weight, out_gain)
    nn.init.zeros_(out.bias)
    mods.append(out)
    return nn.Sequential(*mods)


def export_mlp(net: nn.Sequential) -> dict[str, np.ndarray]:
    """The linear layers of ``net`` as ``w0, b0, ...`` (w transposed to [in, out])."""
    arrays: dict[str, np.ndarray] = {}
    linears = [m for m in net if isinstance(m, nn.Linear)]
    for i, lin in enumerate(linears):
        arrays[f"w{i}"] = lin.weight.detach().cpu().numpy().T.copy()
        arrays[f"b{i}"] = lin.bias.detach().cpu().numpy().copy()
    return arrays


class Actor(nn.Module):
    """The decentralised actor: the agent's own observation in, a distribution out."""

    def __init__(self, spec: PolicySpec, hidden: int = 256, layers: int = 3, init_log_std=0.0):
        super().__init__()
        self.discrete = spec.discrete
        self.net = mlp(spec.obs_dim, hidden, spec.act_dim, layers, out_gain=0.01)
        if not self.discrete:
            self.log_std = nn.Parameter(torch.full((spec.act_dim,), float(init_log_std)))
            # the action bounds (``ppo.bound_coef``'s): buffers, not in the state dict
            space = spec.action_space
            for name, value in (("low", space.low), ("high", space.high)):
                bound = torch.as_tensor(np.asarray(value, np.float32).reshape(-1))
                self.register_buffer(name, bound, persistent=False)

    def distribution(self, obs: torch.Tensor):
        out = self.net(obs)
        if self.discrete:
            return Categorical(logits=out)
        return Normal(out, self.log_std.clamp(-5.0, 2.0).exp().expand_as(out))

    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor):
        """``(logp [B, K], entropy [B])``: per action dimension for Box, K = 1 for Discrete."""
        return self.log_prob_of(self.distribution(obs), actions)

    def log_prob_of(self, dist, actions: torch.Tensor):
        """``log_prob`` from the distribution ``distribution(obs)`` gave."""
        if self.discrete:
            return dist.log_prob(actions.long()).unsqueeze(-1), dist.entropy()
        return dist.log_prob(actions), dist.entropy().sum(-1)

    def export(self) -> ActorWeights:
        arrays = export_mlp(self.net)
        if self.discrete:
            return ActorWeights("categorical", arrays)
        arrays["log_std"] = self.log_std.detach().clamp(-5.0, 2.0).cpu().numpy().copy()
        return ActorWeights("gaussian", arrays)


class Critic(nn.Module):
    """V(s): the centralised (or local) observation in, one value out."""

    def __init__(self, in_dim: int, hidden: int = 256, layers: int = 3):
        super().__init__()
        self.net = mlp(in_dim, hidden, 1, layers, out_gain=1.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(-1)
