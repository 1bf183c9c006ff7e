"""Self-imitation (``selector.mode: sil``): the loss on hand-computed numbers with its
gradients, and the update: PPO on the policy's own trajectories only, then the
self-imitation steps on the effective ones, own and borrowed, exactly as written out here."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from learner.algo.ppo import PPOAlgorithm
from learner.algo.sil import sil_loss
from learner.contract.config import ConfigError, PPOConfig, SelectorConfig, TrainConfig
from learner.contract.mapping import PolicySpec
from tests.support.fixtures import episode, traj


def test_the_loss_by_hand():
    logp = torch.log(torch.tensor([[0.5], [0.25], [1.0]])).requires_grad_()
    values = torch.tensor([0.0, 2.0, 1.0], requires_grad=True)
    returns = torch.tensor([1.0, 1.0, 3.0])
    loss, terms = sil_loss(logp, values, returns, value_coef=0.1)
    terms = {key: float(value.detach()) for key, value in terms.items()}
    # (R - V)+ = 1, 0, 2: policy -(ln 0.5 x 1 + 0 + 0 x 2) / 3, value 0.5 (1 + 0 + 4) / 3
    assert terms["sil_policy_loss"] == pytest.approx(math.log(2.0) / 3)
    assert terms["sil_value_loss"] == pytest.approx(5 / 6)
    assert terms["sil_positive"] == pytest.approx(2 / 3)
    assert float(loss.detach()) == pytest.approx(math.log(2.0) / 3 + 0.1 * 5 / 6)
    d_logp, d_values = torch.autograd.grad(loss, [logp, values])
    # the policy term's (R - V)+ is a fixed weight: the values' gradient is the value term's
    torch.testing.assert_close(d_logp, torch.tensor([[-1 / 3], [0.0], [-2 / 3]]))
    torch.testing.assert_close(d_values, 0.1 * torch.tensor([-1 / 3, 0.0, -2 / 3]))


def _algo(selector: SelectorConfig) -> PPOAlgorithm:
    box = gym.spaces.Box(-1, 1, (2,), np.float32)
    specs = {p: PolicySpec(p, "boat", box, box, critic_dim=4) for p in ("p0", "p1")}
    cfg = PPOConfig(hidden=8, minibatch_size=4, epochs=2, fast_update=False)
    return PPOAlgorithm(specs, None, cfg, selector, seed=2)


def _episodes():
    """p1's first walk won (effective); its second did not (plain, return 0 below the
    threshold 1); it borrows p0's two won walks."""
    acts = np.array([[0.2, -0.1], [0.9, 0.3], [-0.5, 0.1], [0.0, 0.0]], np.float32)
    return [
        episode(
            traj("a", "p0", [0, 0, 0, 1.0], True, act_dim=2, actions=acts),
            traj("b", "p1", [0, 0, 0, 2.0], True, act_dim=2, actions=acts[::-1].copy()),
        ),
        episode(
            traj("a", "p0", [0, 0.5, 0, 1.0], True, act_dim=2, actions=acts[::-1].copy()),
            traj("b", "p1", [0, 0, 0, 0.0], False, act_dim=2, actions=acts),
            scene_id=1,
        ),
    ]


def _discounted(rewards, gamma=0.99):
    out, running = [], 0.0
    for r in reversed(rewards):
        running = r + gamma * running
        out.append(running)
    return out[::-1]


@pytest.mark.parametrize("weight", ["vtrace", "ratio"])  # no effect: SIL's R either way
def test_the_update_is_ppo_on_own_steps_then_the_written_out_self_imitation(weight):
    sel = SelectorConfig(
        mode="sil", sil_coef=0.7, sil_value_coef=0.05, sil_epochs=2, borrowed_weight=weight
    )
    algo = _algo(sel)
    stats = algo.update(_episodes())
    # p1: PPO on its own 8 steps; self-imitation on its won walk and p0's two (12 steps)
    assert stats["p1/losses/samples"] == 8
    assert stats["p1/selector/borrowed_steps"] == 8
    assert stats["p1/selector/sil_samples"] == 12
    assert 0 < stats["p1/selector/sil_positive"] <= 1
    assert math.isnan(stats["p1/selector/borrowed_adv_mean"])  # nothing borrowed into PPO

    # the same PPO update of own steps (the selector off), then the steps written out
    ref = _algo(SelectorConfig(enabled=False))
    ref.update(_episodes())
    eps = _episodes()
    # its own won walk first, then the borrowed ones, the higher return first
    chosen = [("b", eps[0]), ("a", eps[1]), ("a", eps[0])]
    obs = torch.as_tensor(np.concatenate([ep.trajectories[a].obs for a, ep in chosen]))
    acts = torch.as_tensor(np.concatenate([ep.trajectories[a].actions for a, ep in chosen]))
    cobs = torch.as_tensor(np.concatenate([ref.critic_input(ep, a)[:-1] for a, ep in chosen]))
    ret = torch.tensor(
        [r for a, ep in chosen for r in _discounted(ep.trajectories[a].rewards.tolist())]
    )
    actor, critic, optim = ref.actors["p1"], ref.critics["p1"], ref.optims["p1"]
    for _ in range(2):  # p0's self-imitation drew its permutations first (12 steps)
        ref.rng.permutation(12)
    for _ in range(2):  # sil_epochs, minibatches of 4
        perm = torch.as_tensor(ref.rng.permutation(12))
        for start in range(0, 12, 4):
            idx = perm[start : start + 4]
            logp = actor.distribution(obs[idx]).log_prob(acts[idx]).sum(-1)
            gap = (ret[idx] - critic(cobs[idx])).clamp(min=0)
            loss = -(logp * gap.detach()).mean() + 0.05 * 0.5 * gap.pow(2).mean()
            optim.zero_grad()
            (0.7 * loss).backward()
            torch.nn.utils.clip_grad_norm_(actor.parameters(), 0.5)
            torch.nn.utils.clip_grad_norm_(critic.parameters(), 0.5)
            optim.step()
    for module in ("actors", "critics"):
        for name, want in getattr(ref, module)["p1"].state_dict().items():
            got = getattr(algo, module)["p1"].state_dict()[name]
            torch.testing.assert_close(got, want, atol=1e-6, rtol=0, msg=name)
    moved = _algo(SelectorConfig(enabled=False))
    moved.update(_episodes())  # PPO alone ends elsewhere: the self-imitation steps count
    gap = max(
        float((a - b).detach().abs().max())
        for a, b in zip(
            moved.actors["p1"].parameters(), algo.actors["p1"].parameters(), strict=True
        )
    )
    assert gap > 1e-4


def test_a_policy_without_effective_trajectories_has_no_self_imitation_steps():
    stats = _algo(SelectorConfig(mode="sil")).update(_episodes())
    assert stats["p0/selector/sil_samples"] == 12  # its two won walks and p1's
    lost = [
        episode(
            traj("a", "p0", [0, 0, 0.0], False, act_dim=2),
            traj("b", "p1", [0, 0, -1.0], False, act_dim=2),
        )
    ]
    # p0's return 0 is the round's top 40 %: auxiliary; p1's -1 is plain, and it borrows none
    stats = _algo(SelectorConfig(mode="sil", share_ratio=0.0)).update(lost)
    assert stats["p0/selector/sil_samples"] == 3
    assert stats["p1/selector/own_steps"] == 3 and "p1/selector/sil_samples" not in stats
    assert stats["p1/losses/samples"] == 3


@pytest.mark.parametrize(
    "data, field",
    [
        ({"selector": {"mode": "imitate"}}, "selector.mode"),
        ({"selector": {"sil_coef": -1.0}}, "selector.sil_coef"),
        ({"selector": {"sil_epochs": 0}}, "selector.sil_epochs"),
        ({"selector": {"mode": "sil"}, "runtime": {"learner_ranks": 2}}, "learner_ranks"),
    ],
)
def test_bad_settings_are_refused(data, field):
    with pytest.raises(ConfigError, match=field):
        TrainConfig.from_dict(data)
    assert SelectorConfig().mode == "borrow"  # the default borrows into the PPO batch
