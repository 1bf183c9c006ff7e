"""The stacked PPO update (``ppo.fast_update``) against the plain loop of ``train_batch``:
the same seed and batches give the same losses, gradients, parameters, Adam state and
generator state, for both heads, both ratio modes and both gradient clips, with policies
of different batch sizes (so different numbers of minibatches) and architectures."""

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch

import envs
from learner.algo.diagnostics import RATIO_KEYS
from learner.algo.factory import make_algorithm
from learner.algo.ppo import PPOAlgorithm
from learner.algo.ppo_fast import TERMS, StackedGroup, train_stacked
from learner.algo.ppo_loss import WEIGHT
from learner.contract import columns as C
from learner.contract.config import PPOConfig, SelectorConfig, TrainConfig
from learner.contract.mapping import PolicySpec
from learner.contract.problem import build_problem
from learner.contract.runner import SceneRunner, collect
from tests.support.walks import walk_algo, walk_round

ATOL = 1e-5
OBS, ACT = 5, 3
# policy: (observation size, transitions in its batch); "c" has another architecture
POLICIES = {"a": (OBS, 300), "b": (OBS, 170), "c": (OBS + 2, 200)}


def _algo(head: str, mode: str, clip: str, pids=("a", "b")) -> PPOAlgorithm:
    act_space = gym.spaces.Discrete(ACT) if head == "categorical" else gym.spaces.Box(-1, 1, (ACT,))
    specs = {}
    for pid in pids:
        obs_dim = POLICIES[pid][0]
        obs_space = gym.spaces.Box(-1.0, 1.0, (obs_dim,), np.float32)
        specs[pid] = PolicySpec(pid, pid, obs_space, act_space, critic_dim=2 * obs_dim)
    cfg = PPOConfig(
        hidden=32, minibatch_size=64, epochs=2, ratio_mode=mode, grad_clip=clip, lr=1e-3
    )
    return PPOAlgorithm(specs, None, cfg, SelectorConfig(), seed=3)


@torch.no_grad()
def _batches(algo: PPOAlgorithm, seed: int = 0) -> dict[str, dict[str, torch.Tensor]]:
    """A batch per policy: actions drawn from its actor, behaviour log-probs near its own
    (the batches are only read: both paths train on the same)."""
    gen = torch.Generator().manual_seed(seed)
    out = {}
    for pid, actor in algo.actors.items():
        obs_dim, n = POLICIES[pid]
        obs = torch.randn(n, obs_dim, generator=gen)
        dist = actor.distribution(obs)
        actions = dist.sample()
        logp, _ = actor.log_prob(obs, actions)
        out[pid] = {
            C.OBS: obs,
            C.CRITIC_OBS: torch.randn(n, 2 * obs_dim, generator=gen),
            C.ACTIONS: actions,
            C.LOGP: logp + 0.3 * torch.randn(logp.shape, generator=gen),
            C.ADVANTAGES: torch.randn(n, generator=gen),
            C.RETURNS: torch.randn(n, generator=gen),
            C.VALUES: torch.randn(n, generator=gen),
            C.BORROWED: torch.zeros(n, dtype=torch.bool),
        }
    return out


def _weigh(batches: dict[str, dict[str, torch.Tensor]]) -> None:
    """Every other step weighted in [0, 1] (V-trace's rho of a borrowed step), the rest 1."""
    gen = torch.Generator().manual_seed(5)
    for batch in batches.values():
        n = batch[C.OBS].shape[0]
        rho = torch.rand(n, generator=gen)
        batch[WEIGHT] = torch.where(torch.arange(n) % 2 == 0, rho, 1.0)


def _assert_same_state(plain: PPOAlgorithm, fast: PPOAlgorithm) -> None:
    for pid in plain.actors:
        for module in ("actors", "critics"):
            got = getattr(fast, module)[pid].state_dict()
            for name, want in getattr(plain, module)[pid].state_dict().items():
                torch.testing.assert_close(got[name], want, atol=ATOL, rtol=0, msg=name)
        want_params = [*plain.actors[pid].parameters(), *plain.critics[pid].parameters()]
        got_params = [*fast.actors[pid].parameters(), *fast.critics[pid].parameters()]
        for w, g in zip(want_params, got_params, strict=True):
            want, got = plain.optims[pid].state[w], fast.optims[pid].state[g]
            assert float(got["step"]) == float(want["step"])
            torch.testing.assert_close(got["exp_avg"], want["exp_avg"], atol=ATOL, rtol=0)
            torch.testing.assert_close(got["exp_avg_sq"], want["exp_avg_sq"], atol=ATOL, rtol=0)
    assert fast.rng.bit_generator.state == plain.rng.bit_generator.state


@pytest.mark.parametrize("head", ["gaussian", "categorical"])
@pytest.mark.parametrize("mode", ["ratio", "difference"])
@pytest.mark.parametrize("weighted", [False, True])
def test_one_minibatch_gives_the_same_losses_and_gradients(head, mode, weighted):
    algo = _algo(head, mode, "separate")
    batches = _batches(algo)
    if weighted:  # selector.borrowed_weight "vtrace": a fixed weight per step
        _weigh(batches)
    pids = ["a", "b"]
    group = StackedGroup(
        [algo.actors[p] for p in pids],
        [algo.critics[p] for p in pids],
        [algo.optims[p] for p in pids],
    )
    idx = {
        p: torch.as_tensor(np.random.default_rng(1).permutation(POLICIES[p][1])[:64]) for p in pids
    }
    data = {col: torch.stack([batches[p][col][idx[p]] for p in pids]) for col in batches["a"]}
    terms = group.gradients(2, data, algo.cfg, ent_coef=0.05)
    grads = group.split(group.grad)
    cfg = algo.cfg
    loss = terms[:, 0] + cfg.vf_coef * terms[:, 1] - 0.05 * terms[:, 2]  # TERMS' order
    for p, pid in enumerate(pids):
        params = [*algo.actors[pid].parameters(), *algo.critics[pid].parameters()]
        want_loss, want_terms = algo.minibatch_loss(pid, batches[pid], idx[pid], 0.05)
        want_grads = torch.autograd.grad(want_loss, params)
        torch.testing.assert_close(loss[p], want_loss.detach(), atol=ATOL, rtol=0)
        for i, name in enumerate(TERMS):
            torch.testing.assert_close(terms[p, i], want_terms[name], atol=ATOL, rtol=0)
        for g, want in zip(grads, want_grads, strict=True):
            torch.testing.assert_close(g[p], want, atol=ATOL, rtol=0)
        assert float(want_loss.detach().abs()) > 1e-3  # not a trivially zero comparison


@pytest.mark.parametrize("head", ["gaussian", "categorical"])
@pytest.mark.parametrize("mode", ["ratio", "difference"])
@pytest.mark.parametrize("clip", ["separate", "joint"])
def test_two_updates_give_the_same_statistics_parameters_and_adam_state(head, mode, clip):
    plain, fast = _algo(head, mode, clip), _algo(head, mode, clip)
    for seed in (0, 1):  # the second starts from a non-empty Adam state
        batches = _batches(plain, seed)
        want = {pid: plain.train_batch(pid, b, 0.02) for pid, b in batches.items()}
        got = train_stacked(
            batches, fast.actors, fast.critics, fast.optims, fast.cfg, fast.rng, 0.02
        )
        assert list(got) == list(want)
        for pid in want:
            assert list(got[pid]) == list(want[pid])
            assert got[pid] == pytest.approx(want[pid], abs=ATOL, nan_ok=True)
        assert want["a"]["clipfrac"] > 0  # the clip was at work
        _assert_same_state(plain, fast)


def _borrowing(batches: dict[str, dict[str, torch.Tensor]]) -> None:
    """Every third step borrowed, its behaviour log-probs far from the learner's."""
    for batch in batches.values():
        borrowed = torch.arange(batch[C.OBS].shape[0]) % 3 == 0
        batch[C.BORROWED] = borrowed
        batch[C.LOGP] = batch[C.LOGP] - 0.5 * borrowed.unsqueeze(-1)


@pytest.mark.parametrize("head", ["gaussian", "categorical"])
@pytest.mark.parametrize("mode", ["ratio", "difference"])
@pytest.mark.parametrize("weighted", [False, True])
def test_own_and_borrowed_ratio_statistics_are_the_same_both_ways(head, mode, weighted):
    plain, fast = _algo(head, mode, "separate"), _algo(head, mode, "separate")
    batches = _batches(plain)
    _borrowing(batches)
    if weighted:
        _weigh(batches)
    want = {pid: plain.train_batch(pid, b, 0.02, split=True) for pid, b in batches.items()}
    got = train_stacked(
        batches, fast.actors, fast.critics, fast.optims, fast.cfg, fast.rng, 0.02, split=True
    )
    for pid in want:
        assert RATIO_KEYS <= set(want[pid])
        assert list(got[pid]) == list(want[pid])
        assert got[pid] == pytest.approx(want[pid], abs=ATOL)
        # the borrowed steps start further from their behaviour: clipped more often
        assert want[pid]["borrowed_clipfrac"] > want[pid]["own_clipfrac"] > 0
        assert want[pid]["borrowed_abs_log_ratio"] > want[pid]["own_abs_log_ratio"]
    _assert_same_state(plain, fast)


def test_policies_of_other_architectures_train_in_their_own_group():
    plain = _algo("gaussian", "ratio", "separate", ("c", "a", "b"))
    fast = _algo("gaussian", "ratio", "separate", ("c", "a", "b"))
    batches = _batches(plain)
    want = {pid: plain.train_batch(pid, b, 0.01) for pid, b in batches.items()}
    got = train_stacked(batches, fast.actors, fast.critics, fast.optims, fast.cfg, fast.rng, 0.01)
    assert list(got) == ["c", "a", "b"]
    for pid in want:
        assert got[pid] == pytest.approx(want[pid], abs=ATOL, nan_ok=True)
    _assert_same_state(plain, fast)


@pytest.mark.parametrize(
    "mapping, selector",
    [
        ("kind", {}),
        ("agent", {}),
        ("agent", {"borrowed_weight": "vtrace"}),
        ("agent", {"mode": "sil"}),
        ("kind", {"own_weight": 3.0}),
        ("kind", {"own_weight": 3.0, "own_weight_on": "advantage"}),
        ("agent", {"mode": "sil", "behaviour_correction": "vtrace"}),
        ("agent", {"behaviour_correction": "vtrace"}),
    ],
)
def test_update_with_the_fast_path_is_the_plain_update(mapping, selector):
    """``PPOAlgorithm.update`` on recorded episodes of a discrete toy scene, both ways: one
    policy for both walkers, or one each (they borrow each other's effective walks, as
    on-policy steps, V-trace's, or for self-imitation after the epochs)."""
    selector = dict(selector)
    ppo = {"behaviour_correction": selector.pop("behaviour_correction", "none")}
    algos = []
    for fast_update in (False, True):
        cfg = TrainConfig.from_dict(
            {
                "env": "tests.support.toy_env:WalkEnv",
                "eval_episodes": 0,
                "policy_mapping": mapping,
                "selector": selector,
                "ppo": {
                    "hidden": 16,
                    "minibatch_size": 32,
                    "epochs": 2,
                    "fast_update": fast_update,
                    **ppo,
                },
            }
        )
        problem = build_problem(cfg)
        algos.append(make_algorithm(cfg, problem.specs, problem.mapping))
    runner = SceneRunner(envs.make(cfg.env), problem.mapping, 0, 0, worker_id="scene-0")
    runner.set_weights(algos[0].actor_weights(), 0)
    episodes = collect([runner], 400)
    plain, fast = (algo.update(episodes, 0.25) for algo in algos)
    assert list(fast) == list(plain)
    assert fast == pytest.approx(plain, abs=ATOL, nan_ok=True)
    _assert_same_state(*algos)
    if mapping == "agent":
        pid = next(iter(algos[0].actors))
        assert plain[f"{pid}/selector/borrowed_steps"] > 0
        sil = selector.get("mode") == "sil"
        assert np.isfinite(plain[f"{pid}/selector/borrowed_ratio_q90"]) != sil
        assert (plain.get(f"{pid}/selector/sil_samples", 0) > 0) == sil


def _half_plain(items):
    """The toy's walks all end in success: call every other one plain."""
    items = [replace(s, label="plain") if i % 2 else s for i, s in enumerate(items)]
    effective = np.concatenate([np.full(len(s.trajectory), s.label != "plain") for s in items])
    return items, effective


def test_own_weight_weighs_the_batchs_effective_steps():
    """With ``selector.own_weight`` 3 and one policy for both walkers (nobody to borrow
    from), the policy's batch weighs an effective step's surrogate 3 times a plain one's,
    at a mean weight of 1."""
    algo = walk_algo(selector={"own_weight": 3.0})
    _, pid, items = walk_round(algo)
    items, effective = _half_plain(items)
    assert 0 < effective.mean() < 1 and not any(s.borrowed for s in items)
    weight = algo.batch(pid, items)[WEIGHT].numpy()
    assert weight.mean() == pytest.approx(1.0, rel=1e-5)
    assert weight[effective] == pytest.approx(3 * weight[~effective][0], rel=1e-5)
    assert weight[~effective] == pytest.approx(weight[~effective][0], rel=1e-5)


def test_own_weight_on_the_advantage_scales_them_before_the_normalisation():
    """``selector.own_weight_on: advantage``: the batch's advantages, not a ``WEIGHT``, carry
    the factors (an effective step's 3 times a plain one's, at a mean factor of 1)."""
    algos = [walk_algo(), walk_algo(selector={"own_weight": 3.0, "own_weight_on": "advantage"})]
    algos[1].load_state_dict(algos[0].state_dict())
    _, pid, items = walk_round(algos[0])
    items, effective = _half_plain(items)
    plain, weighted = (algo.batch(pid, items) for algo in algos)
    factor = (weighted[C.ADVANTAGES] / plain[C.ADVANTAGES]).numpy()
    assert factor.mean() == pytest.approx(1.0, rel=1e-4)
    assert factor[effective] == pytest.approx(3 * factor[~effective][0], rel=1e-4)
    assert np.all(weighted[WEIGHT].numpy() == 1.0)  # own steps' surrogates unweighted


def _out_of_bounds(algo: PPOAlgorithm, coef: float) -> PPOAlgorithm:
    """``ppo.bound_coef`` on, and the Gaussian means pushed beyond [-1, 1] in two of the
    three action dimensions (output biases of +-2)."""
    algo.cfg = replace(algo.cfg, bound_coef=coef)
    with torch.no_grad():
        for actor in algo.actors.values():
            actor.net[-1].bias.copy_(torch.tensor([2.0, -2.0, 0.0]))
    return algo


@pytest.mark.parametrize("mode", ["ratio", "difference"])
def test_the_bound_loss_has_the_same_gradient_both_ways(mode):
    algo = _out_of_bounds(_algo("gaussian", mode, "separate"), coef=0.5)
    batches = _batches(algo)
    pids = ["a", "b"]
    group = StackedGroup(
        [algo.actors[p] for p in pids],
        [algo.critics[p] for p in pids],
        [algo.optims[p] for p in pids],
    )
    idx = {p: torch.arange(64) for p in pids}
    data = {col: torch.stack([batches[p][col][idx[p]] for p in pids]) for col in batches["a"]}
    group.gradients(2, data, algo.cfg, ent_coef=0.05)
    grads = group.split(group.grad)
    bias_at = [name for name, _ in algo.actors["a"].named_parameters()].index("net.6.bias")
    for p, pid in enumerate(pids):
        params = [*algo.actors[pid].parameters(), *algo.critics[pid].parameters()]
        loss, _ = algo.minibatch_loss(pid, batches[pid], idx[pid], 0.05)
        want_grads = torch.autograd.grad(loss, params)
        for g, want in zip(grads, want_grads, strict=True):
            torch.testing.assert_close(g[p], want, atol=ATOL, rtol=0)
        # the bound's part of the output bias's gradient: 2 coef (mean - bound) per sample,
        # about 2 x 0.5 x (+1, -1, 0), beside a surrogate's of order 0.01 (out_gain 0.01)
        algo.cfg = replace(algo.cfg, bound_coef=0.0)
        plain, _ = algo.minibatch_loss(pid, batches[pid], idx[pid], 0.05)
        algo.cfg = replace(algo.cfg, bound_coef=0.5)
        without = torch.autograd.grad(plain, params)[bias_at]
        bound_part = want_grads[bias_at] - without
        torch.testing.assert_close(bound_part, torch.tensor([1.0, -1.0, 0.0]), atol=0.1, rtol=0)


def test_the_bound_loss_brings_the_means_inside_the_bounds():
    """Ten updates with bound_coef 1, both paths: the means that started at +-2 end within
    0.25 of the bounds (1.14-1.15 measured); without the loss they stay beyond 1.8 (1.98)."""
    ends = {}
    for coef in (0.0, 1.0):
        plain = _out_of_bounds(_algo("gaussian", "ratio", "separate"), coef)
        fast = _out_of_bounds(_algo("gaussian", "ratio", "separate"), coef)
        for seed in range(10):
            batches = _batches(plain, seed)
            for pid, b in batches.items():
                plain.train_batch(pid, b, 0.0)
            train_stacked(batches, fast.actors, fast.critics, fast.optims, fast.cfg, fast.rng, 0.0)
        _assert_same_state(plain, fast)
        obs = torch.randn(500, OBS, generator=torch.Generator().manual_seed(9))
        with torch.no_grad():
            ends[coef] = fast.actors["a"].distribution(obs).mean.abs().mean(0)
    assert float(ends[0.0][:2].min()) > 1.8
    assert float(ends[1.0][:2].max()) < 1.25
