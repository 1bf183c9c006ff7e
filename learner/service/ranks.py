"""The learner's update spread over ``runtime.learner_ranks`` processes: rank 0 is the
learner actor itself, ranks 1..N-1 are Ray actors (``RankActor``) holding copies of its
networks and optimisers. Together they form one ``torch.distributed`` group (gloo on CPU,
NCCL on GPU) and train every policy with ``ddp.train_shard``, the plain loop's math on the
whole batch (``tests/learner/algo/test_ddp.py``).

Per round rank 0 keeps everything that needs the round's every episode (the selector,
GAE, the dropped unlikely steps: ``PPOAlgorithm.batches``), cuts each policy's batch into
N contiguous shards (the global batch is the shards end to end in rank order) and sends
rank r its shards with the generator's state, the learning rate and the entropy weight.
Every rank then trains the policies in the same order; the ranks' parameters and Adam
states stay equal, so rank 0's networks are the run's, and the helpers hold nothing rank 0
does not: a checkpoint is rank 0's, and a resumed run starts its helpers from it.

The stacked ``ppo.fast_update`` path is not used with more than one rank: the data-parallel
update trains one policy at a time.
"""

from __future__ import annotations

import datetime
import os
import socket
from typing import Any

import ray
import torch
import torch.distributed as dist

from learner.algo.ddp import backend_for, train_shard
from learner.algo.factory import make_algorithm
from learner.algo.ppo_loss import WEIGHT
from learner.contract import columns as C
from learner.contract.config import TrainConfig
from learner.contract.problem import build_problem

SHARDED = (C.OBS, C.CRITIC_OBS, C.ACTIONS, C.LOGP, C.ADVANTAGES, C.RETURNS, C.VALUES)
LOOPBACK = ("127.0.0.1", "localhost", "::1")
TIMEOUT = datetime.timedelta(minutes=10)  # a collective waiting longer fails the update


def shard_rows(n: int, ranks: int) -> list[tuple[int, int]]:
    """The contiguous rows [lo, hi) of each rank's shard of ``n`` rows, in rank order,
    as equal as they can be."""
    bounds = [n * r // ranks for r in range(ranks + 1)]
    return list(zip(bounds[:-1], bounds[1:], strict=True))


def cut(batches: dict[str, dict[str, torch.Tensor]], ranks: int) -> list[dict]:
    """Each rank's shard of every policy's batch (the columns ``train_shard`` reads), as
    CPU tensors for the wire."""
    shards: list[dict[str, dict[str, torch.Tensor]]] = [{} for _ in range(ranks)]
    for pid, batch in batches.items():
        for r, (lo, hi) in enumerate(shard_rows(int(batch[C.OBS].shape[0]), ranks)):
            shards[r][pid] = {col: batch[col][lo:hi] for col in (*SHARDED, WEIGHT) if col in batch}
    return shards


def train_policies(algo, shards: dict, lr: float, ent_coef: float, group=None) -> dict:
    """``train_shard`` of every policy of ``shards`` in order, at learning rate ``lr``."""
    out = {}
    for pid, shard in shards.items():
        for param_group in algo.optims[pid].param_groups:
            param_group["lr"] = lr
        shard = {col: t.to(algo.device) for col, t in shard.items()}
        out[pid] = train_shard(
            algo.actors[pid],
            algo.critics[pid],
            algo.optims[pid],
            shard,
            algo.cfg,
            algo.rng,
            ent_coef,
            group,
        )
    return out


def helper_options(rt) -> dict[str, Any]:
    """Ray options of a helper rank: as the learner actor's, no CPU reserved (the scenes
    have them), ``learner_gpus`` GPUs, on the node with the ``learner`` resource if any."""
    options: dict[str, Any] = {"num_cpus": 0, "num_gpus": rt.learner_gpus}
    if "learner" in (ray.cluster_resources() or {}):
        options["resources"] = {"learner": 0.001}
    return options


def group_address(host: str) -> str:
    """Where the ranks meet rank 0: on loopback (its interface for gloo's pairs too) when
    the learner serves loopback only (``runtime.host``, one machine), else at its node's
    address."""
    if host in LOOPBACK:
        os.environ.setdefault("GLOO_SOCKET_IFNAME", "lo")
        return "127.0.0.1"
    return ray.util.get_node_ip_address()


def free_port(address: str) -> int:
    with socket.socket() as s:
        s.bind((address, 0))
        return int(s.getsockname()[1])


class RankActor:
    """Rank ``rank`` (>= 1) of the learner's group: the run's networks and optimisers,
    started from rank 0's state."""

    def __init__(self, cfg_dict: dict[str, Any], device: str, state: dict[str, Any]):
        cfg = TrainConfig.from_dict(cfg_dict)
        if device == "cpu":
            torch.set_num_threads(cfg.runtime.learner_threads)
        problem = build_problem(cfg)
        self.device = device
        self.algo = make_algorithm(cfg, problem.specs, problem.mapping, device)
        self.algo.load_state_dict(state)

    def join(self, address: str, port: int, rank: int, world: int) -> int:
        """Join the group (returns when every rank has); the process id."""
        if address in LOOPBACK:
            os.environ.setdefault("GLOO_SOCKET_IFNAME", "lo")
        dist.init_process_group(
            backend_for(self.device),
            init_method=f"tcp://{address}:{port}",
            rank=rank,
            world_size=world,
            timeout=TIMEOUT,
        )
        return os.getpid()

    def train(self, shards: dict, rng_state: dict, lr: float, ent_coef: float) -> dict:
        self.algo.rng.bit_generator.state = rng_state
        return train_policies(self.algo, shards, lr, ent_coef)

    def parameters(self) -> dict[str, list]:
        """Every policy's actor and critic parameters (for tests and checks)."""
        return {
            pid: [p.detach().cpu() for p in (*a.parameters(), *self.algo.critics[pid].parameters())]
            for pid, a in self.algo.actors.items()
        }

    def leave(self) -> None:
        if dist.is_initialized():
            dist.destroy_process_group()


class RankGroup:
    """Rank 0's side: starts the helper ranks, joins the group with them and trains each
    round's batches over all of them (``PPOAlgorithm.trainer``)."""

    def __init__(self, cfg: TrainConfig, algo, device: str, options: dict[str, Any] | None = None):
        self.algo = algo
        self.world = cfg.runtime.learner_ranks
        address = group_address(cfg.runtime.host)
        port = free_port(address)
        state = ray.put(algo.state_dict())
        remote = ray.remote(RankActor).options(**(options or {}))
        self.helpers = [remote.remote(cfg.to_dict(), device, state) for _ in range(self.world - 1)]
        joins = [
            h.join.remote(address, port, r + 1, self.world) for r, h in enumerate(self.helpers)
        ]
        dist.init_process_group(
            backend_for(device),
            init_method=f"tcp://{address}:{port}",
            rank=0,
            world_size=self.world,
            timeout=TIMEOUT,
        )
        self.pids = ray.get(joins)

    def __call__(self, batches: dict, lr: float, ent_coef: float) -> dict[str, dict[str, float]]:
        """Every policy of ``batches`` trained over the group; rank 0's statistics."""
        shards = cut(batches, self.world)
        rng_state = self.algo.rng.bit_generator.state
        refs = [
            h.train.remote(shards[r + 1], rng_state, lr, ent_coef)
            for r, h in enumerate(self.helpers)
        ]
        out = train_policies(self.algo, shards[0], lr, ent_coef)
        ray.get(refs)  # a helper's failure fails the update here
        return out

    def close(self) -> None:
        for h in self.helpers:
            try:
                ray.get(h.leave.remote(), timeout=10)
            except Exception:  # noqa: BLE001 - a dead helper has left already
                pass
            ray.kill(h)
        if dist.is_initialized():
            dist.destroy_process_group()
