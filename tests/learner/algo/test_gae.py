import numpy as np
import pytest

from learner.algo.gae import gae

R = np.array([1.0, 0.0, 2.0], np.float32)
V = np.array([0.5, 0.4, 0.3], np.float32)


def test_gae_with_bootstrap_value():
    # gamma 0.9, lambda 0.8, cut after 3 steps, V(s_3) = 0.2:
    # delta_2 = 2 + 0.9*0.2 - 0.3 = 1.88            A_2 = 1.88
    # delta_1 = 0 + 0.9*0.3 - 0.4 = -0.13           A_1 = -0.13 + 0.72*1.88 = 1.2236
    # delta_0 = 1 + 0.9*0.4 - 0.5 = 0.86            A_0 = 0.86 + 0.72*1.2236 = 1.740992
    adv, ret = gae(R, V, last_value=0.2, terminated=False, gamma=0.9, lam=0.8)
    np.testing.assert_allclose(adv, [1.740992, 1.2236, 1.88], rtol=1e-6)
    np.testing.assert_allclose(ret, adv + V, rtol=1e-6)


def test_gae_with_terminal_ignores_last_value():
    # delta_2 = 2 - 0.3 = 1.7; A_1 = -0.13 + 0.72*1.7 = 1.094; A_0 = 0.86 + 0.72*1.094 = 1.64768
    adv, _ = gae(R, V, last_value=123.0, terminated=True, gamma=0.9, lam=0.8)
    np.testing.assert_allclose(adv, [1.64768, 1.094, 1.7], rtol=1e-6)


def test_lambda_one_is_monte_carlo_return_minus_value():
    # the paper's Eq. 6: G_2 = 2, G_1 = 0.9*2 = 1.8, G_0 = 1 + 0.9*1.8 = 2.62
    adv, ret = gae(R, V, last_value=0.0, terminated=True, gamma=0.9, lam=1.0)
    np.testing.assert_allclose(ret, [2.62, 1.8, 2.0], rtol=1e-6)
    np.testing.assert_allclose(adv, [2.12, 1.4, 1.7], rtol=1e-6)


@pytest.mark.parametrize("lam", [0.0, 0.95])
def test_lambda_zero_is_one_step_td(lam):
    adv, _ = gae(R, V, last_value=0.2, terminated=False, gamma=0.9, lam=lam)
    if lam == 0.0:
        np.testing.assert_allclose(adv, [0.86, -0.13, 1.88], rtol=1e-6)
    else:
        assert adv[2] == pytest.approx(1.88)
