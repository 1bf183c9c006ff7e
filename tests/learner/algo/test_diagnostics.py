"""The own / borrowed measurements of an update (``learner/algo/diagnostics.py``) on
hand-computed numbers, and that ``PPOAlgorithm.update`` logs them under
``<pid>/selector/``, with the start ratio against the behaviour log-probs and the donors'
age of the trajectories it borrowed."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from learner.algo.diagnostics import (
    BATCH_NAMES,
    GROUPS,
    RATIO_KEYS,
    batch_stats,
    clipped_fraction,
    ratio_stats,
)
from learner.algo.ppo import PPOAlgorithm
from learner.algo.ppo_loss import surrogate_loss
from learner.contract.config import PPOConfig, SelectorConfig
from learner.contract.mapping import PolicySpec
from tests.support.fixtures import episode, traj

LN = math.log


def test_ratio_statistics_of_own_and_borrowed_steps_by_hand():
    ratios = torch.tensor([1.0, 1.1, 1.5, 0.5, 2.0, 1.0])
    logp = ratios.log().unsqueeze(-1)
    borrowed = torch.tensor([False, False, False, True, True, True])
    got = ratio_stats(logp, torch.zeros_like(logp), borrowed, 0.2, "ratio")
    assert set(got) == RATIO_KEYS
    # own 1.0, 1.1, 1.5; quantiles interpolate linearly: q10 at 0.2 of the way 1.0 -> 1.1
    assert got["own_ratio_mean"] == pytest.approx(1.2)
    assert got["own_ratio_q10"] == pytest.approx(1.02)
    assert got["own_ratio_q50"] == pytest.approx(1.1)
    assert got["own_ratio_q90"] == pytest.approx(1.42)  # 1.1 + 0.8 x 0.4
    assert got["own_abs_log_ratio"] == pytest.approx((LN(1.1) + LN(1.5)) / 3)
    assert got["own_clipfrac"] == pytest.approx(1 / 3)  # 1.5 only
    # borrowed 0.5, 2.0, 1.0
    assert got["borrowed_ratio_mean"] == pytest.approx(3.5 / 3)
    assert got["borrowed_ratio_q10"] == pytest.approx(0.6)
    assert got["borrowed_ratio_q50"] == pytest.approx(1.0)
    assert got["borrowed_ratio_q90"] == pytest.approx(1.8)
    assert got["borrowed_abs_log_ratio"] == pytest.approx(2 * LN(2.0) / 3)
    assert got["borrowed_clipfrac"] == pytest.approx(2 / 3)


def test_a_group_without_steps_gives_nan():
    logp = torch.zeros(4, 2)
    got = ratio_stats(logp, logp, torch.zeros(4, dtype=torch.bool), 0.2, "ratio")
    assert got["own_ratio_q50"] == 1.0 and got["own_clipfrac"] == 0.0
    assert all(math.isnan(got[f"borrowed_{n}"]) for n in ("ratio_mean", "ratio_q90", "clipfrac"))


@pytest.mark.parametrize("mode", ["ratio", "difference"])
def test_the_clip_fraction_is_the_surrogates(mode):
    gen = torch.Generator().manual_seed(0)
    logp_old = torch.randn(200, 3, generator=gen) - 1.0
    logp = logp_old + 0.3 * torch.randn(200, 3, generator=gen)
    _, stats = surrogate_loss(logp, logp_old, torch.randn(200, generator=gen), 0.05, mode)
    got = clipped_fraction(logp, logp_old, 0.05, mode)
    assert 0.05 < float(stats["clipfrac"]) < 0.95
    assert float(got.mean()) == pytest.approx(float(stats["clipfrac"]), abs=1e-7)


def test_batch_statistics_by_hand():
    adv = torch.tensor([1.0, -1.0, 2.0, 3.0, -2.0])
    values = torch.tensor([0.0, 0.0, 0.0, 1.0, 1.0])
    returns = torch.tensor([1.0, 1.0, 1.0, 1.0, 3.0])
    log_rho = torch.tensor([0.0, 0.0, 0.0, LN(3.0), LN(0.5)])
    borrowed = torch.tensor([False, False, False, True, True])
    got = batch_stats(adv, values, returns, log_rho, borrowed, 0.2)
    assert set(got) == {f"{g}_{n}" for g in GROUPS for n in BATCH_NAMES}
    assert got["own_adv_mean"] == pytest.approx(2 / 3)
    assert got["own_adv_std"] == pytest.approx(math.sqrt(7 / 3))  # Bessel's n - 1
    assert got["own_adv_pos"] == pytest.approx(2 / 3)
    assert got["own_value_mse"] == pytest.approx(1.0)
    assert got["own_start_ratio_q50"] == pytest.approx(1.0)
    assert (got["own_start_abs_log_ratio"], got["own_start_clipfrac"]) == (0.0, 0.0)
    assert got["borrowed_adv_mean"] == pytest.approx(0.5)
    assert got["borrowed_adv_std"] == pytest.approx(math.sqrt(12.5))
    assert got["borrowed_adv_pos"] == pytest.approx(0.5)
    assert got["borrowed_value_mse"] == pytest.approx(2.0)  # (0 + 2^2) / 2
    # start ratios 3 and 0.5
    assert got["borrowed_start_ratio_q10"] == pytest.approx(0.75)
    assert got["borrowed_start_ratio_q50"] == pytest.approx(1.75)
    assert got["borrowed_start_ratio_q90"] == pytest.approx(2.75)
    assert got["borrowed_start_abs_log_ratio"] == pytest.approx((LN(3.0) + LN(2.0)) / 2)
    assert got["borrowed_start_clipfrac"] == 1.0


def _pair(fast_update: bool) -> PPOAlgorithm:
    box = gym.spaces.Box(-1, 1, (2,), np.float32)
    specs = {p: PolicySpec(p, "boat", box, box, critic_dim=4) for p in ("p0", "p1")}
    cfg = PPOConfig(hidden=8, minibatch_size=4, epochs=2, fast_update=fast_update)
    algo = PPOAlgorithm(specs, None, cfg, SelectorConfig(), seed=1)
    algo.version = 7
    return algo


def _episodes():
    """p1 borrows p0's won walk (acted by weights version 5: age 2) and the won walk of
    the league's snapshot p0@v3 (age 4); behaviour log-probs log 0.5 per dimension."""
    acts = np.array([[0.2, -0.1], [0.4, 0.3], [-0.5, 0.1]], np.float32)
    return [
        episode(
            traj("a", "p0", [0, 0, 1.0], True, act_dim=2, actions=acts, version=5),
            traj("b", "p1", [0, 0, 0.0], False, act_dim=2, actions=acts, version=7),
        ),
        episode(
            traj("a", "p0@v3", [0, 0, 0, 1.0], True, act_dim=2, actions=acts[[0, 1, 2, 0]]),
            traj("b", "p1", [0, 0, 0, 0.0], False, act_dim=2, actions=acts[[0, 1, 2, 0]]),
            scene_id=1,
        ),
    ]


@pytest.mark.parametrize("fast_update", [False, True])
def test_update_logs_own_and_borrowed_apart_under_the_selector(fast_update):
    algo = _pair(fast_update)
    eps = _episodes()
    with torch.no_grad():  # p1's log-probs of the borrowed actions before the update
        logp = [
            algo.actors["p1"].log_prob(torch.as_tensor(t.obs), torch.as_tensor(t.actions))[0]
            for t in (ep.trajectories["a"] for ep in eps)
        ]
    log_rho = torch.cat(logp).sum(-1) - 2 * LN(0.5)
    stats = algo.update(eps)
    s = "p1/selector/"
    assert stats[f"{s}borrowed_steps"] == 7
    assert stats[f"{s}donor_age_mean"] == pytest.approx((3 * 2 + 4 * 4) / 7)
    assert stats[f"{s}donor_age_max"] == 4
    want = torch.quantile(log_rho.double().exp(), torch.tensor([0.1, 0.5, 0.9]).double())
    got = [stats[f"{s}borrowed_start_ratio_q{q}"] for q in (10, 50, 90)]
    assert got == pytest.approx(want.tolist(), rel=1e-5)
    assert stats[f"{s}borrowed_start_abs_log_ratio"] == pytest.approx(
        float(log_rho.abs().mean()), rel=1e-5
    )
    for key in RATIO_KEYS:  # the epochs' ratios, with the selector's statistics
        assert f"p1/selector/{key}" in stats and f"p1/losses/{key}" not in stats
    assert not math.isnan(stats[f"{s}borrowed_ratio_q50"])
    assert stats["p0/selector/own_value_mse"] > 0
    assert math.isnan(stats["p0/selector/borrowed_adv_mean"])  # p0 borrowed nothing
