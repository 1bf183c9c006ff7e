"""The ONNX graph of an actor against the numpy actor the scene workers use: over
10,000 random and 1,000 recorded observations, onnxruntime's actions equal
``NumpyActor``'s within 1e-5 (max abs) for a Box policy (USV), a Discrete one
(soccer) and a deterministic Box one (MADDPG's head)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learner.algo.networks import Actor
from learner.contract.config import TrainConfig
from learner.contract.inference import ActorWeights, NumpyActor
from learner.contract.problem import build_problem
from learner.serve.graph import actor_graph
from learner.serve.parity import compare, random_observations, recorded_observations
from learner.serve.policies import Bundle, PolicySet

TOL = 1e-5


def trained_like_actor(env: str, pid: str, seed: int = 0) -> ActorWeights:
    """A freshly initialised actor whose output layer is scaled up, so that its actions
    and logits are of order 1 like a trained one's (at init they are ~0.01)."""
    torch.manual_seed(seed)
    spec = build_problem(TrainConfig.from_dict({"env": env})).specs[pid]
    actor = Actor(spec)
    with torch.no_grad():
        actor.net[-1].weight.mul_(100.0)
        actor.net[-1].bias.uniform_(-0.5, 0.5)
        if not spec.discrete:
            actor.log_std.uniform_(-1.0, 0.0)
    return actor.export()


def onnx_policy(weights: ActorWeights) -> PolicySet:
    meta = {
        "kind": "k",
        "weights_version": 0,
        "obs_space": {"shape": [weights.arrays["w0"].shape[0]]},
    }
    model = actor_graph(weights).SerializeToString()
    return PolicySet(Bundle({"p": model}, {"p": meta}))


def observations(weights: ActorWeights, source: str, env: str, agent: str) -> np.ndarray:
    """10,000 random observations or 1,000 recorded from scripted episodes."""
    if source == "random":
        return random_observations(weights.arrays["w0"].shape[0])
    return recorded_observations(env, agent)


@pytest.mark.parametrize("source", ["random", "recorded"])
def test_box_policy_usv_matches_the_numpy_actor(source):
    weights = trained_like_actor("usv", "attacker")
    obs = observations(weights, source, "usv", "attacker")
    expected, _ = NumpyActor(weights).act(obs, np.random.default_rng(0), deterministic=True)
    action, dist = onnx_policy(weights).run("p", obs)
    assert action.shape == expected.shape == (len(obs), 2)
    assert np.abs(action - expected).max() <= TOL
    assert np.abs(expected).max() > 0.1  # the actions are not all ~0
    np.testing.assert_array_equal(dist[:, :2], action)
    np.testing.assert_allclose(
        dist[:, 2:], np.broadcast_to(weights.arrays["log_std"], (len(obs), 2))
    )


@pytest.mark.parametrize("source", ["random", "recorded"])
def test_discrete_policy_soccer_matches_the_numpy_actor(source):
    weights = trained_like_actor("soccer", "blue_striker")
    obs = observations(weights, source, "soccer", "blue_striker")
    actor = NumpyActor(weights)
    expected, _ = actor.act(obs, np.random.default_rng(0), deterministic=True)
    action, logits = onnx_policy(weights).run("p", obs)
    assert action.dtype == np.int64 and action.shape == (len(obs),)
    np.testing.assert_array_equal(action, expected)
    assert np.abs(logits - actor.forward(obs)).max() <= TOL
    assert len(np.unique(expected)) > 1  # more than one action is taken


def test_deterministic_box_head_matches_the_numpy_actor():
    rng = np.random.default_rng(3)
    arrays = {
        "w0": rng.standard_normal((5, 8)).astype(np.float32),
        "b0": rng.standard_normal(8).astype(np.float32),
        "w1": rng.standard_normal((8, 2)).astype(np.float32),
        "b1": rng.standard_normal(2).astype(np.float32),
        "low": np.array([-1.0, 0.0], np.float32),
        "high": np.array([1.0, 4.0], np.float32),
        "noise_std": np.float32(0.1),
    }
    weights = ActorWeights("deterministic", arrays)
    obs = random_observations(5)
    expected, _ = NumpyActor(weights).act(obs, rng, deterministic=True)
    action, _ = onnx_policy(weights).run("p", obs)
    assert np.abs(action - expected).max() <= TOL


def test_compare_reports_the_errors():
    weights = trained_like_actor("soccer", "blue_striker")
    obs = random_observations(weights.arrays["w0"].shape[0], n=500)
    result = compare(onnx_policy(weights), "p", weights, obs)
    assert result["observations"] == 500 and result["mismatches"] == 0
    assert result["action_max_abs"] == 0.0 and result["raw_max_abs"] <= TOL
