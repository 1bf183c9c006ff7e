import math

import pytest
import torch

from learner.algo.ppo_loss import explained_variance, surrogate_loss


def _loss_and_grad(p_new: float, p_old: float, adv: float, eps: float, mode: str):
    logp = torch.tensor([[math.log(p_new)]], requires_grad=True)
    logp_old = torch.tensor([[math.log(p_old)]])
    loss, _ = surrogate_loss(logp, logp_old, torch.tensor([adv]), eps, mode)
    loss.backward()
    return float(loss.detach()), float(logp.grad)


@pytest.mark.parametrize(
    "p_new, adv, loss, grad",
    [
        (0.55, 1.0, -1.1, -1.1),  # r = 1.1 inside [0.8, 1.2]: L = -r A, dL/dlogp = -r A
        (0.75, 1.0, -1.2, 0.0),  # r = 1.5, A > 0: clipped at 1.2, no gradient
        (0.75, -1.0, 1.5, 1.5),  # r = 1.5, A < 0: the unclipped term is the min
        (0.25, -1.0, 0.8, 0.0),  # r = 0.5, A < 0: clipped at 0.8, no gradient
        (0.25, 1.0, -0.5, -0.5),  # r = 0.5, A > 0: unclipped
    ],
)
def test_ratio_mode(p_new, adv, loss, grad):
    got_loss, got_grad = _loss_and_grad(p_new, 0.5, adv, 0.2, "ratio")
    assert got_loss == pytest.approx(loss, abs=1e-6)
    assert got_grad == pytest.approx(grad, abs=1e-6)


@pytest.mark.parametrize(
    "p_new, adv, loss, grad",
    [
        (0.53, 1.0, -0.03, -0.53),  # d = 0.03 inside [-0.05, 0.05]: dL/dlogp = -p A
        (0.60, 1.0, -0.05, 0.0),  # d = 0.1, A > 0: clipped at 0.05
        (0.60, -1.0, 0.10, 0.60),  # d = 0.1, A < 0: unclipped is the min
        (0.40, -1.0, -0.05, 0.0),  # d = -0.1, A < 0: min(0.1, 0.05) is the clipped term
        (0.40, 2.0, 0.20, -0.80),  # d = -0.1, A = 2: unclipped, grad -p A
    ],
)
def test_difference_mode(p_new, adv, loss, grad):
    got_loss, got_grad = _loss_and_grad(p_new, 0.5, adv, 0.05, "difference")
    assert got_loss == pytest.approx(loss, abs=1e-6)
    assert got_grad == pytest.approx(grad, abs=1e-6)


def test_difference_mode_is_per_action_dimension():
    # two dims: densities 0.53 and 0.45 against 0.5; A = 1; mean over the two terms
    logp = torch.log(torch.tensor([[0.53, 0.45]]))
    logp_old = torch.log(torch.tensor([[0.5, 0.5]]))
    loss, _ = surrogate_loss(logp, logp_old, torch.tensor([1.0]), 0.05, "difference")
    assert float(loss) == pytest.approx(-(0.03 - 0.05) / 2, abs=1e-6)


def test_tiny_probabilities_stay_finite():
    logp = torch.tensor([[-200.0]], requires_grad=True)
    logp_old = torch.tensor([[-1e4]])  # p_old ~ 0: the plain ratio would be inf
    for mode in ("ratio", "difference"):
        loss, stats = surrogate_loss(logp, logp_old, torch.tensor([1.0]), 0.2, mode)
        loss.backward()
        assert math.isfinite(float(loss.detach())) and math.isfinite(float(logp.grad))
        assert math.isfinite(float(stats["approx_kl"]))
        logp.grad = None


def test_clipfrac_counts_clipped_samples():
    logp = torch.log(torch.tensor([[0.5], [0.55], [0.75], [0.25]]))
    logp_old = torch.log(torch.full((4, 1), 0.5))
    _, stats = surrogate_loss(logp, logp_old, torch.ones(4), 0.2, "ratio")
    assert float(stats["clipfrac"]) == pytest.approx(0.5)  # r = 1.5 and 0.5 are outside


def test_explained_variance():
    assert explained_variance(torch.tensor([1.0, 2.0, 3.0]), torch.tensor([1.0, 2.0, 3.0])) == 1.0
    ev = explained_variance(torch.zeros(4), torch.tensor([1.0, -1.0, 1.0, -1.0]))
    assert ev == pytest.approx(0.0)


def _edge_logps(mode: str) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """[2 policies, 12 steps, K = 2] log-probs whose ratios (or differences) sit inside the
    clip, outside it, exactly on its bounds, beyond the log-ratio limit and above LOGP_MAX,
    with advantages of both signs and some exactly zero."""
    from learner.algo.ppo_loss import LOG_RATIO_LIMIT, LOGP_MAX

    g = torch.Generator().manual_seed(3)
    old = torch.randn(2, 12, 2, generator=g) - 1.0
    new = old + 0.3 * torch.randn(2, 12, 2, generator=g)
    eps = 0.2
    if mode == "ratio":  # a log-ratio of exactly log(1 + eps), and one beyond the limit
        new[0, 0] = old[0, 0] + torch.tensor([math.log(1 + eps), 0.0])
        new[0, 1] = old[0, 1] + torch.tensor([LOG_RATIO_LIMIT + 5.0, 0.0])
        new[1, 2] = old[1, 2] - torch.tensor([LOG_RATIO_LIMIT + 5.0, 0.0])
    else:  # a difference of exactly eps, and densities above e^LOGP_MAX
        new[0, 0, 0] = torch.log(old[0, 0, 0].exp() + eps)
        new[0, 1] = LOGP_MAX + 1.0
        new[1, 2, 1] = LOGP_MAX
    adv = torch.randn(2, 12, generator=g)
    adv[0, 3] = 0.0
    adv[1, 0] = 0.0
    return new, old, adv


@pytest.mark.parametrize("mode", ["ratio", "difference"])
def test_hand_written_surrogate_gradient_is_autograds(mode):
    from learner.algo.ppo_loss import surrogate_grad, surrogate_old

    new, old, adv = _edge_logps(mode)
    logp = new.clone().requires_grad_()
    want_loss, _ = surrogate_loss(logp, old, adv, 0.2, mode)
    (want_grad,) = torch.autograd.grad(want_loss.sum(), logp)
    grad = surrogate_grad(new, surrogate_old(old, mode), adv, 0.2, mode)
    torch.testing.assert_close(grad.expand_as(want_grad), want_grad, atol=1e-6, rtol=1e-6)
    assert (want_grad == 0).any() and (want_grad != 0).any()  # clipped and unclipped steps


def test_hand_written_value_gradient_is_autograds():
    from learner.algo.ppo_loss import value_grad, value_loss

    values = torch.randn(2, 9).requires_grad_()
    returns = torch.randn(2, 9)
    want = 0.5 * value_loss(values, returns)
    (want_grad,) = torch.autograd.grad(want.sum(), values)
    torch.testing.assert_close(value_grad(values.detach(), returns, 0.5), want_grad)
