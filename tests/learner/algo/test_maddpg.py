"""The MADDPG baseline: TD target, critic input layout, actor export, action
validity, resume equals no stop, and a one-step cooperative game it learns."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from learner.algo.maddpg import MADDPG, gumbel_softmax_st, td_target
from learner.algo.replay import joint_transitions
from learner.contract.config import MADDPGConfig
from learner.contract.episode import AgentTrajectory, Episode
from learner.contract.inference import NumpyActor
from learner.contract.mapping import PolicyMapping

torch.set_num_threads(1)


class StubEnv:
    """Just what ``PolicyMapping`` reads from an env."""

    def __init__(self, spaces: dict[str, tuple[gym.spaces.Box, gym.spaces.Space]]):
        self.possible_agents = list(spaces)
        self._spaces = spaces

    def observation_space(self, agent: str) -> gym.spaces.Box:
        return self._spaces[agent][0]

    def action_space(self, agent: str) -> gym.spaces.Space:
        return self._spaces[agent][1]

    def agent_kind(self, agent: str) -> str:
        return agent.rpartition("_")[0] or agent


def box(dim: int, low=-1.0, high=1.0) -> gym.spaces.Box:
    return gym.spaces.Box(np.full(dim, low, np.float32), np.full(dim, high, np.float32))


def setup(spaces, mode: str = "kind"):
    env = StubEnv(spaces)
    mapping = PolicyMapping(env, mode=mode)
    return env, mapping, mapping.specs(env)


def trajectory(agent, env, steps, rng, terminated=True, obs=None, actions=None, rewards=None):
    obs_dim = env.observation_space(agent).shape[0]
    space = env.action_space(agent)
    if actions is None:
        if isinstance(space, gym.spaces.Discrete):
            actions = rng.integers(space.n, size=steps).astype(np.int64)
        else:
            actions = rng.uniform(space.low, space.high, (steps, space.shape[0])).astype(np.float32)
    done = np.zeros(steps, bool)
    done[-1] = terminated
    return AgentTrajectory(
        agent=agent,
        policy_id="",
        version=0,
        obs=rng.standard_normal((steps, obs_dim)).astype(np.float32) if obs is None else obs,
        actions=actions,
        logp=np.zeros((steps, 1), np.float32),
        rewards=rng.standard_normal(steps).astype(np.float32) if rewards is None else rewards,
        terminated=done,
        truncated=~done & (np.arange(steps) == steps - 1),
        success=np.zeros(steps, bool),
        last_obs=rng.standard_normal(obs_dim).astype(np.float32),
    )


def random_episodes(env, lengths: dict[str, int], count: int, rng, scene_id: int = 0):
    return [
        Episode(
            scene_id=scene_id,
            worker_id="w",
            trajectories={
                a: trajectory(a, env, n, rng, terminated=n % 2 == 0) for a, n in lengths.items()
            },
        )
        for _ in range(count)
    ]


def test_td_target_hand_computed():
    # a 3-step trajectory, gamma 0.9: two bootstrapped steps, then the terminal one
    y = td_target(
        torch.tensor([1.0, 2.0, 3.0]),
        torch.tensor([0.0, 0.0, 1.0]),
        torch.tensor([10.0, 20.0, 30.0]),
        gamma=0.9,
    )
    assert torch.allclose(y, torch.tensor([1.0 + 9.0, 2.0 + 18.0, 3.0]))
    # truncation is not termination: a bool mask works the same
    y = td_target(torch.tensor([0.5]), torch.tensor([False]), torch.tensor([-2.0]), 0.5)
    assert float(y) == pytest.approx(-0.5)


def test_critic_input_layout_two_agents():
    env, mapping, specs = setup({"a": (box(3), box(2)), "b": (box(2), gym.spaces.Discrete(3))})
    rng = np.random.default_rng(0)
    ep = Episode(
        scene_id=0,
        worker_id="w",
        trajectories={
            "a": trajectory("a", env, 3, rng),
            "b": trajectory("b", env, 2, rng, actions=np.array([2, 0], np.int64)),
        },
    )
    a, b = ep.trajectories["a"], ep.trajectories["b"]

    tb = joint_transitions(ep, "b", mapping, specs)
    assert tb.slot_policies == ["b", "a"]
    assert tb.obs.shape == (3, 5) and tb.actions.shape == (2, 5)
    np.testing.assert_array_equal(tb.obs[:2, 0:2], b.obs)  # own obs first
    np.testing.assert_array_equal(tb.obs[2, 0:2], b.last_obs)
    np.testing.assert_array_equal(tb.obs[:3, 2:5], a.obs)  # then the other's
    np.testing.assert_array_equal(tb.actions[:, 0:3], [[0, 0, 1], [1, 0, 0]])  # own one-hot
    np.testing.assert_array_equal(tb.actions[:, 3:5], a.actions[:2])
    np.testing.assert_array_equal(tb.next_alive, [[True, True], [True, True]])

    ta = joint_transitions(ep, "a", mapping, specs)
    assert ta.slot_policies == ["a", "b"]
    assert ta.obs.shape == (4, 5) and ta.actions.shape == (3, 5)
    np.testing.assert_array_equal(ta.obs[:3, 0:3], a.obs)
    np.testing.assert_array_equal(ta.obs[:2, 3:5], b.obs)
    np.testing.assert_array_equal(ta.obs[2, 3:5], b.last_obs)  # b's final observation
    np.testing.assert_array_equal(ta.obs[3, 3:5], 0.0)  # b has left
    np.testing.assert_array_equal(ta.actions[:, 0:2], a.actions)
    np.testing.assert_array_equal(ta.actions[:, 2:5], [[0, 0, 1], [1, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(ta.next_alive, [[True, True], [True, False], [True, False]])
    np.testing.assert_array_equal(ta.rewards, a.rewards)

    algo = MADDPG(specs, mapping, MADDPGConfig(hidden=8, layers=1))
    for pid in ("a", "b"):
        assert algo.critics[pid][0].in_features == 5 + 5  # obs 3 + 2, actions 2 + 3


def test_actor_export_matches_numpy_actor():
    spaces = {
        "a": (
            box(4),
            gym.spaces.Box(np.array([0.2, -1.0], np.float32), np.array([1.0, 3.0], np.float32)),
        ),
        "b": (box(3), gym.spaces.Discrete(5)),
    }
    _, mapping, specs = setup(spaces)
    algo = MADDPG(specs, mapping, MADDPGConfig(hidden=16, layers=2, noise_std=0.3))
    with torch.no_grad():  # move off the near-zero initial output
        for actor in algo.actors.values():
            for p in actor.parameters():
                p.add_(torch.randn(p.shape, generator=torch.Generator().manual_seed(1)))
    weights = algo.actor_weights()
    assert weights["a"].head == "deterministic" and weights["b"].head == "categorical"
    assert weights["a"].arrays["noise_std"].shape == () and weights["a"].arrays[
        "noise_std"
    ] == np.float32(0.3)
    rng = np.random.default_rng(0)
    for pid, spec in specs.items():
        obs = rng.standard_normal((64, spec.obs_dim)).astype(np.float32)
        act, _ = NumpyActor(weights[pid]).act(obs, rng, deterministic=True)
        with torch.no_grad():
            torch_act = algo.actors[pid].action(torch.as_tensor(obs)).numpy()
        if spec.discrete:
            np.testing.assert_array_equal(act, torch_act.argmax(-1))
            np.testing.assert_allclose(
                NumpyActor(weights[pid]).forward(obs),
                algo.actors[pid](torch.as_tensor(obs)).detach().numpy(),
                atol=1e-5,
            )
        else:
            np.testing.assert_allclose(act, torch_act, atol=1e-5)


def test_box_actions_in_bounds_and_discrete_one_hot():
    low, high = np.array([0.2, -1.0], np.float32), np.array([1.0, 3.0], np.float32)
    spaces = {"a": (box(3), gym.spaces.Box(low, high)), "b": (box(3), gym.spaces.Discrete(4))}
    _, mapping, specs = setup(spaces)
    algo = MADDPG(specs, mapping, MADDPGConfig(hidden=16, layers=2))
    obs = torch.randn(256, 3, generator=torch.Generator().manual_seed(0)) * 100.0
    with torch.no_grad():
        algo.actors["a"].net[-1].weight.mul_(1e4)  # saturate the output tanh
        a = algo.actors["a"].action(obs).numpy()
        b = algo.actors["b"].action(obs).numpy()
        st = gumbel_softmax_st(torch.randn(256, 4), tau=1.0, generator=torch.Generator())
    assert (a >= low).all() and (a <= high).all()
    assert (a[:, 0] < 0.21).any() or (a[:, 0] > 0.99).any()  # saturated: the bounds are reached
    noisy, _ = NumpyActor(algo.actor_weights()["a"]).act(obs.numpy(), np.random.default_rng(0))
    assert (noisy >= low).all() and (noisy <= high).all()
    for one_hot in (b, st.numpy()):
        assert set(np.unique(one_hot)) <= {0.0, 1.0}
        np.testing.assert_array_equal(one_hot.sum(-1), 1.0)


def test_resume_equals_no_stop():
    spaces = {
        "x_0": (box(3), box(2)),
        "x_1": (box(3), box(2)),
        "y_0": (box(2), gym.spaces.Discrete(3)),
    }
    env, mapping, specs = setup(spaces)  # policies "x" (two agents, two layouts) and "y"
    cfg = MADDPGConfig(
        hidden=16, layers=2, batch_size=32, updates_per_round=5, warmup_steps=40, buffer_size=100
    )
    rng = np.random.default_rng(3)
    lengths = {"x_0": 6, "x_1": 4, "y_0": 5}
    rounds = [random_episodes(env, lengths, 3, rng) for _ in range(4)]

    a = MADDPG(specs, mapping, cfg, seed=7)
    for episodes in rounds[:2]:
        a.update(episodes, 0.0)
    assert a.version == 1  # round 1: 3 x (6 + 4) = 30 x-steps < 40, warming up
    state = copy.deepcopy(a.state_dict())
    b = MADDPG(specs, mapping, cfg, seed=99)
    b.load_state_dict(state)
    for episodes in rounds[2:]:  # the buffer wraps around in these rounds
        sa, sb = a.update(episodes, 0.5), b.update(episodes, 0.5)
        assert sa.keys() == sb.keys()
        for key in sa:
            assert sa[key] == pytest.approx(sb[key], rel=1e-6, abs=1e-7), key
    assert a.version == b.version == 3
    assert {
        "x/losses/critic_loss",
        "x/losses/actor_loss",
        "x/q_mean",
        "maddpg/buffer_size",
    } <= sa.keys()
    for pid in specs:
        for key, value in a.actor_weights()[pid].arrays.items():
            np.testing.assert_allclose(value, b.actor_weights()[pid].arrays[key], atol=1e-6)


def test_learns_one_step_cooperative_game():
    """Both agents get r = 1 - 4 (u - 0.5)^2 + [k == 2], u the Box action of "a",
    k the Discrete action of "b": the critic must learn r, the actors u = 0.5 and k = 2."""
    spaces = {"a": (box(2), box(1)), "b": (box(2), gym.spaces.Discrete(3))}
    env, mapping, specs = setup(spaces)
    cfg = MADDPGConfig(
        hidden=32,
        layers=2,
        batch_size=64,
        updates_per_round=400,
        warmup_steps=100,
        actor_lr=3e-3,
        critic_lr=3e-3,
        gamma=0.9,
        max_grad_norm=1.0,
    )
    algo = MADDPG(specs, mapping, cfg, seed=0)
    rng = np.random.default_rng(0)

    def reward(u, k):
        return (1.0 - 4.0 * (u - 0.5) ** 2 + (k == 2)).astype(np.float32)

    episodes = []
    for _ in range(400):
        u = rng.uniform(-1, 1, (1, 1)).astype(np.float32)
        k = rng.integers(3, size=1).astype(np.int64)
        r = reward(u[:, 0], k)
        trajs = {
            "a": trajectory("a", env, 1, rng, actions=u, rewards=r),
            "b": trajectory("b", env, 1, rng, actions=k, rewards=r.copy()),
        }
        episodes.append(Episode(scene_id=0, worker_id="w", trajectories=trajs))
    for _ in range(3):
        stats = algo.update(episodes if algo.version == 0 else [], 0.0)
    assert stats["a/losses/critic_loss"] < 0.05

    obs = torch.as_tensor(rng.standard_normal((200, 4)).astype(np.float32))
    u = torch.as_tensor(rng.uniform(-1, 1, (200, 1)).astype(np.float32))
    k = rng.integers(3, size=200)
    one_hot = torch.nn.functional.one_hot(torch.as_tensor(k), 3).float()
    with torch.no_grad():
        q = algo.critics["a"](torch.cat([obs, u, one_hot], 1)).squeeze(-1).numpy()
        act_a = algo.actors["a"].action(obs[:, :2]).numpy()
        act_b = algo.actors["b"].action(obs[:, 2:]).numpy().argmax(-1)
    assert np.abs(q - reward(u.numpy()[:, 0], k)).mean() < 0.15
    assert np.abs(act_a - 0.5).mean() < 0.15
    assert (act_b == 2).mean() > 0.9
