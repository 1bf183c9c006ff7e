"""The data-parallel PPO epochs (``learner/algo/ddp.py``) against the plain loop of
``train_batch`` on the whole batch: 2 CPU processes (gloo on 127.0.0.1), each with a part
of the batch, end one update (4 minibatches x 2 epochs) with the parameters, Adam step
count and statistics of one process on the whole batch, for both heads, both ratio modes
and both gradient clips, a batch with fixed weights on its surrogate terms (V-trace's rho),
one split leaving some minibatches without any of rank 1's; and a
1-process group gives train_batch's result to the bit.

The 2-process cases share one spawned group (module fixture): its cost is the processes'
start (importing torch), not the updates."""

import os
import socket

import gymnasium as gym
import numpy as np
import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from learner.algo.ddp import sync_parameters, train_shard
from learner.algo.ppo import PPOAlgorithm
from learner.algo.ppo_loss import WEIGHT
from learner.contract import columns as C
from learner.contract.config import PPOConfig, SelectorConfig
from learner.contract.mapping import PolicySpec

ATOL = 1e-6  # measured: at most 9e-8 apart
OBS, ACT, N, SEED = 5, 3, 300, 3
ENT = 0.02
# case: (head, ratio mode, grad clip, the transitions rank 0 holds of N; rank 1 the rest)
CASES = {
    "gaussian-ratio": ("gaussian", "ratio", "separate", 160),
    "gaussian-difference": ("gaussian", "difference", "separate", 160),
    "categorical-ratio": ("categorical", "ratio", "separate", 160),
    "categorical-difference": ("categorical", "difference", "joint", 160),
    # rank 1 holds 3 transitions: some minibatches have none of them
    "gaussian-ratio-uneven": ("gaussian", "ratio", "joint", N - 3),
    # selector.borrowed_weight "vtrace": every other step's surrogate weighted by a rho in [0, 1]
    "gaussian-ratio-weighted": ("gaussian", "ratio", "separate", 160),
    # ppo.bound_coef: the Gaussian means pushed beyond the bounds, the bound loss at work
    "gaussian-ratio-bound": ("gaussian", "ratio", "separate", 160),
}
WEIGHTED = {"gaussian-ratio-weighted"}
BOUNDED = {"gaussian-ratio-bound"}


def _algo(head: str, mode: str, clip: str, bound: bool = False) -> PPOAlgorithm:
    act_space = gym.spaces.Discrete(ACT) if head == "categorical" else gym.spaces.Box(-1, 1, (ACT,))
    obs_space = gym.spaces.Box(-1.0, 1.0, (OBS,), np.float32)
    specs = {"a": PolicySpec("a", "a", obs_space, act_space, critic_dim=2 * OBS)}
    cfg = PPOConfig(
        hidden=32,
        minibatch_size=64,
        epochs=2,
        ratio_mode=mode,
        grad_clip=clip,
        lr=1e-3,
        bound_coef=0.5 if bound else 0.0,
    )
    algo = PPOAlgorithm(specs, None, cfg, SelectorConfig(), seed=SEED)
    if bound:  # means near +2 and -2 in two of the three dimensions
        with torch.no_grad():
            algo.actors["a"].net[-1].bias.copy_(torch.tensor([2.0, -2.0, 0.0]))
    return algo


@torch.no_grad()
def _batch(algo: PPOAlgorithm, weighted: bool = False) -> dict[str, torch.Tensor]:
    """Actions drawn from the actor, behaviour log-probs near its own; ``weighted``: every
    other step's surrogate weighted in [0, 1] (``WEIGHT``, V-trace's rho), the rest 1."""
    gen = torch.Generator().manual_seed(0)
    obs = torch.randn(N, OBS, generator=gen)
    actions = algo.actors["a"].distribution(obs).sample()
    logp, _ = algo.actors["a"].log_prob(obs, actions)
    batch = {
        C.OBS: obs,
        C.CRITIC_OBS: torch.randn(N, 2 * OBS, generator=gen),
        C.ACTIONS: actions,
        C.LOGP: logp + 0.3 * torch.randn(logp.shape, generator=gen),
        C.ADVANTAGES: torch.randn(N, generator=gen) + 0.5,
        C.RETURNS: torch.randn(N, generator=gen),
        C.VALUES: torch.randn(N, generator=gen),
        C.BORROWED: torch.zeros(N, dtype=torch.bool),
    }
    if weighted:
        batch[C.BORROWED] = torch.arange(N) % 2 == 1
        batch[WEIGHT] = torch.where(batch[C.BORROWED], torch.rand(N, generator=gen), 1.0)
    return batch


def _state(algo: PPOAlgorithm, stats: dict[str, float]) -> dict:
    params = [*algo.actors["a"].parameters(), *algo.critics["a"].parameters()]
    return {
        "actor": {k: v.clone() for k, v in algo.actors["a"].state_dict().items()},
        "critic": {k: v.clone() for k, v in algo.critics["a"].state_dict().items()},
        "steps": [float(algo.optims["a"].state[p]["step"]) for p in params],
        "stats": stats,
        "rng": algo.rng.bit_generator.state,
    }


def _rank(rank: int, world: int, port: int, out: str) -> None:
    """One rank of the group: every case on its part of the batch, the result to ``out``."""
    os.environ.setdefault("GLOO_SOCKET_IFNAME", "lo")
    torch.set_num_threads(1)
    dist.init_process_group(
        "gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=world
    )
    try:
        results = {}
        for name, (head, mode, clip, split) in CASES.items():
            algo = _algo(head, mode, clip, name in BOUNDED)
            batch = _batch(algo, name in WEIGHTED)
            if rank == 1:  # rank 1 starts elsewhere: sync_parameters gives it rank 0's
                with torch.no_grad():
                    for p in algo.actors["a"].parameters():
                        p.add_(1.0)
            modules = [algo.actors["a"], algo.critics["a"]]
            sync_parameters(modules)
            part = slice(0, split) if rank == 0 else slice(split, N)
            shard = {key: value[part] for key, value in batch.items()}
            a = algo
            stats = train_shard(
                a.actors["a"], a.critics["a"], a.optims["a"], shard, a.cfg, a.rng, ENT
            )
            results[name] = _state(algo, stats)
        torch.save(results, os.path.join(out, f"rank{rank}.pt"))
    finally:
        dist.destroy_process_group()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def two_ranks(tmp_path_factory) -> list[dict]:
    """Every case run once by a group of 2 spawned processes: each rank's results."""
    out = tmp_path_factory.mktemp("ddp")
    try:
        mp.spawn(_rank, args=(2, _free_port(), str(out)), nprocs=2, join=True)
    except mp.ProcessExitedException:
        # once, on a loaded machine, a rank aborted ("terminate called without an active
        # exception") before any case ran; the cause is not known (a free port taken by another
        # process before rank 0 binds it is one way), so a second group on a new port
        mp.spawn(_rank, args=(2, _free_port(), str(out)), nprocs=2, join=True)
    return [torch.load(out / f"rank{r}.pt", weights_only=False) for r in range(2)]


def _plain(name: str) -> dict:
    head, mode, clip, _ = CASES[name]
    algo = _algo(head, mode, clip, name in BOUNDED)
    stats = algo.train_batch("a", _batch(algo, name in WEIGHTED), ENT)
    return _state(algo, stats)


def _assert_same(got: dict, want: dict, atol: float) -> None:
    for module in ("actor", "critic"):
        for key, value in want[module].items():
            torch.testing.assert_close(got[module][key], value, atol=atol, rtol=0, msg=key)
    assert got["steps"] == want["steps"] == [8.0] * len(want["steps"])  # 4 minibatches x 2
    assert list(got["stats"]) == list(want["stats"])
    assert got["stats"] == pytest.approx(want["stats"], abs=atol, nan_ok=True)
    assert got["rng"] == want["rng"]


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_two_ranks_end_where_one_process_on_the_whole_batch_ends(two_ranks, name):
    want = _plain(name)
    ranks = [results[name] for results in two_ranks]
    for got in ranks:
        _assert_same(got, want, ATOL)
    for module in ("actor", "critic"):  # and the ranks agree with each other to the bit
        for key, value in ranks[0][module].items():
            assert torch.equal(ranks[1][module][key], value), key
    # the update moved the parameters well beyond the tolerance: not a trivial comparison
    start = _algo(*CASES[name][:3], name in BOUNDED).actors["a"].state_dict()
    moved = max(float((want["actor"][k] - v).abs().max()) for k, v in start.items())
    assert moved > 100 * ATOL
    assert want["stats"]["clipfrac"] > 0  # the clip was at work


def test_the_uneven_case_has_minibatches_without_rank_1():
    """The uneven split meets ``train_shard``'s empty share: a minibatch of 64 of 300
    indices holding none of the last 3."""
    rng = np.random.default_rng(SEED)
    empty = 0
    for _ in range(2):
        order = rng.permutation(N)
        empty += sum(not (order[s : s + 64] >= N - 3).any() for s in range(0, N - 63, 64))
    assert empty >= 1


@pytest.mark.parametrize("head", ["gaussian", "categorical"])
def test_a_group_of_one_gives_train_batch_result(head):
    store = dist.HashStore()
    dist.init_process_group("gloo", store=store, rank=0, world_size=1)
    try:
        algo = _algo(head, "ratio", "separate")
        a = algo
        stats = train_shard(
            a.actors["a"], a.critics["a"], a.optims["a"], _batch(algo), a.cfg, a.rng, ENT
        )
        got = _state(algo, stats)
    finally:
        dist.destroy_process_group()
    _assert_same(got, _plain(f"{head}-ratio"), atol=0.0)
