"""``NumpyActor``'s categorical head: what it samples and the log-probs it records."""

from __future__ import annotations

import numpy as np
import pytest

from learner.contract.inference import ActorWeights, NumpyActor

N_ACTIONS = 5


def categorical_actor(seed: int = 0, obs_dim: int = 6, hidden: int = 16) -> NumpyActor:
    rng = np.random.default_rng(seed)
    arrays = {
        "w0": rng.standard_normal((obs_dim, hidden)).astype(np.float32),
        "b0": rng.standard_normal(hidden).astype(np.float32),
        "w1": rng.standard_normal((hidden, N_ACTIONS)).astype(np.float32),
        "b1": rng.standard_normal(N_ACTIONS).astype(np.float32),
    }
    return NumpyActor(ActorWeights("categorical", arrays))


def log_softmax(logits: np.ndarray) -> np.ndarray:
    z = logits.astype(np.float64)
    z = z - z.max(axis=-1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=-1, keepdims=True))


@pytest.mark.parametrize("batch", [1, 2, 7])
def test_the_log_prob_is_the_log_softmax_of_the_chosen_action(batch):
    actor = categorical_actor()
    obs = np.random.default_rng(1).standard_normal((batch, 6)).astype(np.float32)
    act, logp = actor.act(obs, np.random.default_rng(2))
    assert act.dtype == np.int64 and act.shape == (batch,)
    assert logp.dtype == np.float32 and logp.shape == (batch, 1)
    expected = log_softmax(actor.forward(obs))[np.arange(batch), act]
    np.testing.assert_allclose(logp[:, 0], expected, atol=1e-6)


def test_the_draw_is_gumbel_max_over_the_generators_uniforms():
    """The same generator gives the same actions as argmax(log_softmax - log(-log(u))) with
    u the generator's next uniforms: an episode replays from its seeds."""
    actor = categorical_actor()
    obs = np.random.default_rng(3).standard_normal((4, 6)).astype(np.float32)
    ours, reference = np.random.default_rng(9), np.random.default_rng(9)
    logsm = log_softmax(actor.forward(obs)).astype(np.float32)
    for _ in range(200):
        act, _ = actor.act(obs, ours)
        u = reference.random(logsm.shape, dtype=np.float32)
        gumbel = -np.log(-np.log(u + 1e-20) + 1e-20)
        np.testing.assert_array_equal(act, (logsm + gumbel).argmax(axis=-1))


def test_samples_follow_the_softmax_and_deterministic_takes_the_argmax():
    actor = categorical_actor(seed=4)
    obs = np.random.default_rng(5).standard_normal((1, 6)).astype(np.float32) * 0.2
    probs = np.exp(log_softmax(actor.forward(obs))[0])
    rng = np.random.default_rng(6)
    draws = 20_000
    counts = np.bincount([int(actor.act(obs, rng)[0][0]) for _ in range(draws)], minlength=5)
    sigma = np.sqrt(draws * probs * (1 - probs))
    assert np.all(np.abs(counts - draws * probs) < 4 * sigma + 1), (counts, draws * probs)
    act, _ = actor.act(obs, rng, deterministic=True)
    assert int(act[0]) == int(np.argmax(probs))
