"""V-trace (``learner/algo/vtrace.py``) against a hand-computed trajectory, IMPALA's sum
definition and, on-policy, GAE; and ``selector.borrowed_weight: vtrace`` in the PPO batch
and loss: borrowed steps get V-trace's targets, the learner's own log-probs as the
surrogate's old ones and rho as a fixed weight; own steps are as without it."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from learner.algo.gae import gae
from learner.algo.ppo import PPOAlgorithm
from learner.algo.ppo_loss import LEARNER_LOGP, LOG_RHO, WEIGHT
from learner.algo.vtrace import vtrace
from learner.contract import columns as C
from learner.contract.config import PPOConfig, SelectorConfig, TrainConfig
from learner.contract.mapping import PolicySpec
from tests.support.fixtures import episode, traj


def test_a_three_step_trajectory_by_hand():
    # ratios 2, 0.5, 1 truncated at 1: rho = c = (1, 0.5, 1); gamma 0.9, lambda 1
    # deltas: rho_0 (1 + 0.9 x 1 - 0.5) = 1.4, 0.5 (0 + 0.9 x 1.5 - 1) = 0.175, 2 - 1.5 = 0.5
    # v_2 = 1.5 + 0.5 = 2; v_1 = 1 + 0.175 + 0.9 x 0.5 x 0.5 = 1.4; v_0 = 0.5 + 1.4 + 0.9 x 0.9
    # = 2.26; advantages q_s - V(x_s) with q_s = r_s + 0.9 v_{s+1}: 2.26 - 0.5, 0.9 x 2 - 1, 0.5
    adv, targets, rho = vtrace(
        np.array([1.0, 0.0, 2.0], np.float32),
        np.array([0.5, 1.0, 1.5], np.float32),
        last_value=7.0,  # not used: the trajectory terminated
        terminated=True,
        log_rho=np.log([2.0, 0.5, 1.0]),
        gamma=0.9,
        lam=1.0,
        rho_bar=1.0,
        c_bar=1.0,
    )
    np.testing.assert_allclose(targets, [2.26, 1.4, 2.0], atol=1e-6)
    np.testing.assert_allclose(adv, [1.76, 0.8, 0.5], atol=1e-6)
    np.testing.assert_allclose(rho, [1.0, 0.5, 1.0], atol=1e-7)


def _sum_definition(r, v, last, log_rho, gamma, lam, rho_bar, c_bar):
    """IMPALA's Eq. 1, v_s = V(x_s) + sum_t gamma^(t-s) (prod_{s<=i<t} c_i) delta_t V, with
    c_i = lambda min(c_bar, ratio_i), the bootstrap V(x_T) = ``last``."""
    ratio = np.exp(log_rho)
    rho, c = np.minimum(rho_bar, ratio), lam * np.minimum(c_bar, ratio)
    after = np.append(v[1:], last)
    delta = rho * (r + gamma * after - v)
    T = len(r)
    targets = np.array(
        [
            v[s] + sum(gamma ** (t - s) * np.prod(c[s:t]) * delta[t] for t in range(s, T))
            for s in range(T)
        ]
    )
    boot = np.append(lam * targets[1:] + (1 - lam) * v[1:], last)
    return r + gamma * boot - v, targets


@pytest.mark.parametrize("lam, rho_bar, c_bar", [(1.0, 1.0, 1.0), (0.9, 2.0, 0.5)])
def test_the_recursion_is_the_sum_definition(lam, rho_bar, c_bar):
    rng = np.random.default_rng(0)
    r, v = rng.normal(size=12).astype(np.float32), rng.normal(size=12).astype(np.float32)
    log_rho = rng.normal(scale=0.8, size=12)
    adv, targets, rho = vtrace(r, v, 0.7, False, log_rho, 0.95, lam, rho_bar, c_bar)
    want_adv, want_targets = _sum_definition(
        r.astype(np.float64), v.astype(np.float64), 0.7, log_rho, 0.95, lam, rho_bar, c_bar
    )
    np.testing.assert_allclose(targets, want_targets, atol=1e-5)
    np.testing.assert_allclose(adv, want_adv, atol=1e-5)
    np.testing.assert_allclose(rho, np.minimum(rho_bar, np.exp(log_rho)), rtol=1e-6)
    assert (rho < 1).any() and (np.exp(log_rho) > rho_bar).any()  # both truncations bind


@pytest.mark.parametrize("terminated", [True, False])
def test_on_policy_it_is_gae(terminated):
    rng = np.random.default_rng(1)
    r, v = rng.normal(size=9).astype(np.float32), rng.normal(size=9).astype(np.float32)
    adv, targets, rho = vtrace(r, v, 0.4, terminated, np.zeros(9), 0.99, 0.95, 1.0, 1.0)
    want_adv, want_ret = gae(r, v, 0.4, terminated, 0.99, 0.95)
    np.testing.assert_allclose(adv, want_adv, atol=1e-5)
    np.testing.assert_allclose(targets, want_ret, atol=1e-5)
    assert (rho == 1).all()


def _algo(weight: str, fast_update: bool = True) -> PPOAlgorithm:
    box = gym.spaces.Box(-1, 1, (2,), np.float32)
    specs = {p: PolicySpec(p, "boat", box, box, critic_dim=4) for p in ("p0", "p1")}
    cfg = PPOConfig(hidden=8, minibatch_size=4, epochs=2, fast_update=fast_update)
    return PPOAlgorithm(specs, None, cfg, SelectorConfig(borrowed_weight=weight), seed=1)


def _episodes():
    """p1 borrows p0's won walks: behaviour log-probs log 0.5 per dimension, so the ratios
    pi / mu of p1's Gaussian at the start are on both sides of 1."""
    acts = np.array([[0.2, -0.1], [0.9, 0.3], [-0.5, 0.1], [0.0, 0.0]], np.float32)
    return [
        episode(
            traj("a", "p0", [0, 0, 0, 1.0], True, act_dim=2, actions=acts),
            traj("b", "p1", [0, 0, 0, 0.0], False, act_dim=2, actions=acts),
        ),
        episode(
            traj("a", "p0", [0, 0.5, 0, 1.0], True, act_dim=2, actions=acts[::-1].copy()),
            traj("b", "p1", [0, 0, 0, 0.0], False, act_dim=2, actions=acts, terminated=False),
            scene_id=1,
        ),
    ]


def test_borrowed_steps_get_vtrace_targets_own_steps_stay_as_they_were():
    eps = _episodes()
    plain, _ = _algo("ratio").batches(eps)
    algo = _algo("vtrace")
    got, _ = algo.batches(eps)
    b, want = got["p1"], plain["p1"]
    borrowed = b[C.BORROWED]
    assert int(borrowed.sum()) == 8 and int((~borrowed).sum()) == 8
    own = ~borrowed
    for col in (C.ADVANTAGES, C.RETURNS, C.VALUES, C.LOGP):  # own steps: GAE, behaviour
        torch.testing.assert_close(b[col][own], want[col][own], atol=0, rtol=0)
    assert (b[WEIGHT][own] == 1).all()
    # borrowed steps: the learner's own log-probs, rho = min(1, pi / mu) as their weight
    torch.testing.assert_close(b[C.LOGP][borrowed], b[LEARNER_LOGP][borrowed])
    rho = b[LOG_RHO][borrowed].exp().clamp(max=1.0)
    torch.testing.assert_close(b[WEIGHT][borrowed], rho)
    assert 0 < float(rho.min()) < 1 and float(b[LOG_RHO][borrowed].max()) > 0
    # and V-trace's targets on each borrowed walk (the first 4 borrowed rows: episode 1's,
    # the higher return)
    walk = eps[1].trajectories["a"]
    values = b[C.VALUES][borrowed][:4].numpy()
    with torch.no_grad():
        x = torch.as_tensor(algo.critic_input(eps[1], "a"))
        last = float(algo.critics["p1"](x)[-1])
    adv, targets, _ = vtrace(
        walk.rewards, values, last, True, b[LOG_RHO][borrowed][:4].numpy(), 0.99, 0.95, 1, 1
    )
    np.testing.assert_allclose(b[C.RETURNS][borrowed][:4].numpy(), targets, atol=1e-6)
    np.testing.assert_allclose(b[C.ADVANTAGES][borrowed][:4].numpy(), adv, atol=1e-6)
    assert not np.allclose(targets, want[C.RETURNS][borrowed][:4].numpy(), atol=1e-3)


def test_the_weight_multiplies_each_steps_surrogate_after_normalisation():
    algo = _algo("vtrace")
    batch, _ = algo.batches(_episodes())
    b = batch["p1"]
    with torch.no_grad():  # a pi_theta that moved away from the start, so ratios are not 1
        for p in algo.actors["p1"].parameters():
            p.add_(0.3 * torch.randn(p.shape, generator=torch.Generator().manual_seed(0)))
    idx = torch.arange(16)
    _, terms = algo.minibatch_loss("p1", b, idx, 0.0)
    adv = b[C.ADVANTAGES]
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    with torch.no_grad():
        logp, _ = algo.actors["p1"].log_prob(b[C.OBS], b[C.ACTIONS])
    ratio = (logp.sum(-1) - b[C.LOGP].sum(-1)).exp()
    eps = algo.cfg.eps()
    each = torch.min(ratio * adv, ratio.clamp(1 - eps, 1 + eps) * adv)
    want = -(b[WEIGHT] * each).mean()
    torch.testing.assert_close(terms["policy_loss"], want, atol=1e-6, rtol=0)
    assert float((b[WEIGHT] < 1).sum()) > 0
    assert abs(float(want) - float(-each.mean())) > 1e-3  # the weight made a difference


def test_the_data_parallel_update_gets_the_weights():
    """With learner ranks, the batches handed to the ranks carry V-trace's weights, and
    each rank's shard carries its rows of them (``learner.service.ranks.cut``);
    tests/learner/algo/test_ddp.py holds the weighted update to the single process's."""
    from learner.service.ranks import cut

    cfg = TrainConfig.from_dict(
        {"selector": {"borrowed_weight": "vtrace"}, "runtime": {"learner_ranks": 2}}
    )
    assert cfg.runtime.learner_ranks == 2
    algo = _algo("vtrace")
    handed = {}

    def trainer(batches, lr, ent_coef):
        handed.update(batches)
        return {pid: {} for pid in batches}

    algo.trainer = trainer
    algo.update(_episodes())
    weight = handed["p1"][WEIGHT]
    assert float((weight < 1).sum()) > 0  # p1's borrowed steps, truncated
    shards = cut(handed, 2)
    n = int(weight.shape[0])
    assert torch.equal(torch.cat([s["p1"][WEIGHT] for s in shards]), weight)
    assert [int(s["p1"][WEIGHT].shape[0]) for s in shards] == [n // 2, n - n // 2]
    assert math.isfinite(_algo("vtrace").update(_episodes())["p1/losses/policy_loss"])
