"""The handshake of a scene outside Ray: before playing, it asks the learner for its current
weights and checks that they fit its env (``fit_mapping``); a scene that does not fit is
refused with one line (``SceneMismatch``)."""

from __future__ import annotations

import threading
import time
from typing import Any

import grpc
import numpy as np

from learner.contract.client import LearnerClient
from learner.contract.inference import ActorWeights
from learner.contract.mapping import MAPPING_MODES, PolicyMapping, PolicySpec
from scene_workers.client import Backoff


class SceneMismatch(RuntimeError):
    """The learner serves policies that do not fit this scene's env."""


class LearnerRefused(RuntimeError):
    """The learner refused the token, or could not be reached in time."""


def first_weights(
    client: LearnerClient, worker_id: str, timeout: float, stop: threading.Event
) -> Any:
    """The learner's current ``pb.Weights`` (the first message of its weights stream),
    retrying with backoff while it is unreachable, for at most ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    backoff = Backoff()
    while True:
        try:
            stream = client.weights(worker_id, -1)
            msg = next(stream)
            stream.cancel()
            return msg
        except grpc.RpcError as err:
            code = err.code()
            if code in (grpc.StatusCode.UNAUTHENTICATED, grpc.StatusCode.PERMISSION_DENIED):
                raise LearnerRefused(
                    f"the learner at {client.address} refused the token "
                    f"({code.name}: {err.details()})"
                ) from None
            if stop.is_set():
                raise LearnerRefused(
                    f"stopped while waiting for the learner at {client.address}"
                ) from None
            if time.monotonic() > deadline:
                raise LearnerRefused(
                    f"no learner answered at {client.address} within {timeout:g} s "
                    f"({code.name}: {err.details()})"
                ) from None
        backoff.wait(stop)


def _acts_discrete(w: ActorWeights) -> bool:
    """What ``NumpyActor`` does with this head: Discrete actions for a categorical head,
    or a deterministic one without Box bounds (MADDPG's Gumbel actor)."""
    return w.head == "categorical" or (w.head == "deterministic" and "low" not in w.arrays)


def check_actor(pid: str, spec: PolicySpec, w: ActorWeights) -> None:
    """Raise ``SceneMismatch`` unless the learner's actor ``w`` fits the env's ``spec``."""
    n = w.num_layers
    first, last = w.arrays.get("w0"), w.arrays.get(f"w{n - 1}")
    if first is None or last is None or first.ndim != 2 or last.ndim != 2:
        raise SceneMismatch(f"policy {pid!r}: the learner's actor has no w0..w{n - 1} layers")
    if first.shape[0] != spec.obs_dim:
        raise SceneMismatch(
            f"policy {pid!r}: the learner's actor takes {first.shape[0]} observations, "
            f"this env's agents have {spec.obs_dim}"
        )
    if _acts_discrete(w) != spec.discrete:
        raise SceneMismatch(
            f"policy {pid!r}: the learner's actor ({w.head} head) does not fit this env's "
            f"action space {spec.action_space}"
        )
    if last.shape[1] != spec.act_dim:
        raise SceneMismatch(
            f"policy {pid!r}: the learner's actor has {last.shape[1]} outputs, this env's "
            f"action space {spec.action_space} needs {spec.act_dim}"
        )
    if "low" in w.arrays and not (
        np.allclose(w.arrays["low"], spec.action_space.low)
        and np.allclose(w.arrays["high"], spec.action_space.high)
    ):
        raise SceneMismatch(f"policy {pid!r}: the learner's action bounds differ from this env's")


def fit_mapping(env, env_name: str, served: dict[str, ActorWeights]) -> tuple[str, int]:
    """The policy mapping ``(mode, population)`` under which this env's agents are played
    by exactly the policies the learner serves, checked against the agents' spaces."""
    ids = {pid for pid in served if "@" not in pid}  # not the league's snapshots
    offered = []
    for mode in MAPPING_MODES:
        try:
            bases = PolicyMapping(env, mode).policy_ids()
        except ValueError:  # agents that would share a policy have different spaces
            continue
        offered.append(f"{mode}: {', '.join(bases)}")
        population, extra = divmod(len(ids), len(bases))
        if extra or population < 1:
            continue
        mapping = PolicyMapping(env, mode, population)
        if set(mapping.policy_ids()) == ids:
            for pid, spec in mapping.specs(env).items():
                check_actor(pid, spec, served[pid])
            return mode, population
    raise SceneMismatch(
        f"the learner serves policies {', '.join(sorted(ids))}; env {env_name!r} "
        f"(agents {', '.join(env.possible_agents)}) has policies {'; '.join(offered)}"
    )
