"""Acting without torch: an actor's weights as plain numpy arrays, and the
forward pass and sampling a scene runs at every step.

A batch-1 torch forward of a 3 x 256 MLP costs ~40 us on this kind of machine,
the same products in numpy ~14 us, so scene workers act with ``NumpyActor``.
``ActorWeights`` is also what the weights broadcast carries: a head name and
named arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

HEADS = ("gaussian", "categorical", "deterministic")
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
NOISE_BLOCK = 256  # Gaussian noise rows drawn per generator call


@dataclass
class ActorWeights:
    """An actor, exported: ``head`` says how its output becomes an action.

    arrays: ``w0, b0, w1, b1, ...`` (``w`` of shape [in, out]), and per head
    ``log_std`` [act_dim] (gaussian), ``low``/``high`` [act_dim] and
    ``noise_std`` [] (deterministic Box), nothing more (categorical).
    """

    head: str
    arrays: dict[str, np.ndarray]

    @property
    def num_layers(self) -> int:
        return sum(1 for k in self.arrays if k.startswith("w"))


class NumpyActor:
    """``act(obs) -> (actions, logp)`` for a batch of observations of one policy."""

    def __init__(self, weights: ActorWeights):
        if weights.head not in HEADS:
            raise ValueError(f"actor head: unknown {weights.head!r}; known: {HEADS}")
        self.head = weights.head
        a = weights.arrays
        n = weights.num_layers
        self._layers = [
            (np.ascontiguousarray(a[f"w{i}"], np.float32), np.asarray(a[f"b{i}"], np.float32))
            for i in range(n)
        ]
        self._hidden = self._layers[:-1]
        self._out_w, self._out_b = self._layers[-1]
        if self.head == "gaussian":
            self._log_std = np.asarray(a["log_std"], np.float32)
            self._std = np.exp(self._log_std)
            self._logp_const = -self._log_std - np.float32(_LOG_SQRT_2PI)
            self._noise_rng: np.random.Generator | None = None
            self._noise = self._noise_logp = np.zeros((0, self._std.shape[0]), np.float32)
            self._noise_at = 0
        self._box = "low" in a
        if self._box:
            self._low = np.asarray(a["low"], np.float32)
            self._high = np.asarray(a["high"], np.float32)
            self._noise = float(a["noise_std"])

    def forward(self, obs: np.ndarray) -> np.ndarray:
        x = obs
        for w, b in self._hidden:
            x = x @ w
            x += b
            np.tanh(x, out=x)
        x = x @ self._out_w
        x += self._out_b
        return x

    def _gaussian_noise(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``n`` rows of scaled noise std * eps and their log-densities. They are drawn from
        ``rng`` ``NOISE_BLOCK`` rows at a time (one call instead of one per step); a new
        generator (a new episode) starts a new block, so an episode's draws depend only on
        its own generator."""
        if rng is not self._noise_rng or self._noise_at + n > len(self._noise):
            rows = max(NOISE_BLOCK, n)
            eps = rng.standard_normal((rows, self._std.shape[0]), dtype=np.float32)
            self._noise_logp = self._logp_const - 0.5 * eps * eps
            eps *= self._std
            self._noise, self._noise_rng, self._noise_at = eps, rng, 0
        i = self._noise_at
        self._noise_at = i + n
        return self._noise[i : i + n], self._noise_logp[i : i + n]

    def act(
        self, obs: np.ndarray, rng: np.random.Generator, deterministic: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Sample actions for ``obs`` [N, obs_dim]: ``(actions, logp [N, K])``."""
        out = self.forward(obs)
        if self.head == "gaussian":
            if deterministic:
                return out, np.zeros_like(out)
            noise, logp = self._gaussian_noise(rng, out.shape[0])
            out += noise
            return out, logp
        if self.head == "categorical" or not self._box:
            shifted = out - out.max(axis=-1, keepdims=True)
            logsm = shifted - np.log(np.exp(shifted).sum(axis=-1, keepdims=True))
            if deterministic:
                act = logsm.argmax(axis=-1)
            else:  # Gumbel-max: argmax(logsm - log(-log(u))), computed in place in u
                u = rng.random(out.shape, dtype=np.float32)
                u += 1e-20
                np.log(u, out=u)
                np.negative(u, out=u)
                u += 1e-20
                np.log(u, out=u)
                act = np.subtract(logsm, u, out=u).argmax(axis=-1)
            act = act.astype(np.int64, copy=False)
            return act, logsm[np.arange(act.shape[0]), act][:, None]
        # deterministic Box actor (MADDPG): tanh squashed into the bounds, plus exploration noise
        act = self._low + (np.tanh(out) + 1.0) * 0.5 * (self._high - self._low)
        if not deterministic and self._noise > 0:
            act = act + self._noise * (self._high - self._low) * 0.5 * rng.standard_normal(
                act.shape, dtype=np.float32
            )
            np.clip(act, self._low, self._high, out=act)
        return act.astype(np.float32), np.zeros((act.shape[0], act.shape[1]), np.float32)
