"""Behaviour cloning of demonstrations into the actor-critics of a PPO algorithm: the warm
start ``imitation`` (ML-Agents' behavioral_cloning; the pretraining of Rajeswaran et al.
2018's DAPG). Not in the paper.

Per policy, over every demonstrated trajectory of an agent that policy plays
(``mapping.policy_for(agent, scene)``, whoever acted in it):

- the actor minimises the negative log-likelihood of the demonstrated actions;
- with ``value``, the critic (central or local, as PPO's) minimises 0.5 x the squared error
  against the demonstrations' discounted returns (lambda = 1; a cut trajectory bootstrapped
  with 0, which only the last ~1 / (1 - gamma) steps before a cut feel).

``epochs`` passes of shuffled minibatches with an Adam of its own (the PPO optimisers start
fresh afterwards). The weights ``version`` does not change. A Gaussian actor's log-std is
fitted too, so it shrinks towards the demonstrations' spread (a scripted player's, none):
PPO then explores less; soccer's actions are discrete.
"""

from __future__ import annotations

import numpy as np
import torch

from learner.algo.gae import gae
from learner.algo.ppo_loss import value_loss
from learner.contract import columns as C
from learner.contract.config import ImitationConfig
from learner.contract.episode import Episode


def demo_batches(algo, episodes: list[Episode]) -> dict[str, dict[str, torch.Tensor]]:
    """Per policy: observations, critic inputs, actions and discounted returns of every
    demonstrated trajectory of its agents."""
    parts: dict[str, dict[str, list[np.ndarray]]] = {}
    for ep in episodes:
        for agent, traj in ep.trajectories.items():
            if len(traj) == 0:
                continue
            pid = algo.mapping.policy_for(agent, ep.scene_id)
            zeros = np.zeros(len(traj), np.float32)
            _, ret = gae(traj.rewards, zeros, 0.0, True, algo.cfg.gamma, 1.0)
            p = parts.setdefault(pid, {C.OBS: [], C.CRITIC_OBS: [], C.ACTIONS: [], C.RETURNS: []})
            p[C.OBS].append(traj.obs)
            p[C.CRITIC_OBS].append(algo.critic_input(ep, agent)[:-1])
            p[C.ACTIONS].append(traj.actions)
            p[C.RETURNS].append(ret)
    dev = algo.device
    return {
        pid: {k: torch.as_tensor(np.concatenate(v), device=dev) for k, v in p.items()}
        for pid, p in parts.items()
    }


def fit(
    algo, episodes: list[Episode], cfg: ImitationConfig, rng: np.random.Generator
) -> dict[str, float]:
    """Clone ``episodes`` into ``algo``'s actors (and critics); per policy the statistics
    after the last epoch, ``"<policy>/imitation/<name>"``: nll, accuracy (Discrete: the
    share of steps whose most likely action is the demonstrated one), entropy,
    value_loss, samples."""
    stats: dict[str, float] = {}
    for pid, batch in demo_batches(algo, episodes).items():
        actor, critic = algo.actors[pid], algo.critics[pid]
        params = [*actor.parameters(), *(critic.parameters() if cfg.value else ())]
        optim = torch.optim.Adam(params, lr=cfg.lr, eps=1e-5)
        n = int(batch[C.OBS].shape[0])
        mb = min(cfg.minibatch_size, n)
        for _ in range(cfg.epochs):
            order = torch.as_tensor(rng.permutation(n), device=algo.device)
            for start in range(0, n - mb + 1, mb):
                idx = order[start : start + mb]
                logp, _ = actor.log_prob(batch[C.OBS][idx], batch[C.ACTIONS][idx])
                loss = -logp.sum(-1).mean()
                if cfg.value:
                    values = critic(batch[C.CRITIC_OBS][idx])
                    loss = loss + value_loss(values, batch[C.RETURNS][idx])
                optim.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, algo.cfg.max_grad_norm)
                optim.step()
        stats.update(
            {f"{pid}/imitation/{k}": v for k, v in _evaluate(actor, critic, batch).items()}
        )
    return stats


@torch.no_grad()
def _evaluate(actor, critic, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    logp, entropy = actor.log_prob(batch[C.OBS], batch[C.ACTIONS])
    out = {
        "nll": float(-logp.sum(-1).mean()),
        "entropy": float(entropy.mean()),
        "value_loss": float(value_loss(critic(batch[C.CRITIC_OBS]), batch[C.RETURNS])),
        "samples": float(batch[C.OBS].shape[0]),
    }
    if actor.discrete:
        best = actor.distribution(batch[C.OBS]).logits.argmax(-1)
        out["accuracy"] = float((best == batch[C.ACTIONS].long()).float().mean())
    return out
