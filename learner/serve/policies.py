"""Exported policies at work: onnxruntime sessions over the files of ``mpo export``,
and the checks an observation from outside must pass before it reaches one.

No Ray and no gRPC here: the Serve deployment and the gRPC front are shells
around ``PolicySet``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learner.serve.export import INDEX

MAX_BATCH = 16384


class BadRequest(ValueError):
    """A request that cannot be answered; ``code`` names the gRPC status it becomes
    (``INVALID_ARGUMENT`` or ``NOT_FOUND``)."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class Bundle:
    """What a policy set is made of, as plain bytes and dicts (it travels to Ray)."""

    models: dict[str, bytes]  # policy id -> ONNX bytes
    metadata: dict[str, dict[str, Any]]  # policy id -> its <policy>.json


def read_bundle(folder: Path) -> Bundle:
    """The exported policies of ``folder`` (written by ``learner.serve.export``)."""
    index_path = folder / INDEX
    if not index_path.exists():
        raise FileNotFoundError(f"{folder}: no {INDEX} (not an export folder)")
    index = json.loads(index_path.read_text())
    models, metadata = {}, {}
    for pid, entry in index["policies"].items():
        models[pid] = (folder / entry["file"]).read_bytes()
        metadata[pid] = json.loads((folder / f"{pid}.json").read_text())
    return Bundle(models, metadata)


class Catalog:
    """What the served policies accept: which name means which policy, and whether an
    observation fits it. Needs only the metadata (the gRPC front checks with it)."""

    def __init__(self, metadata: dict[str, dict[str, Any]]):
        self.metadata = metadata
        self.obs_dim = {pid: int(np.prod(m["obs_space"]["shape"])) for pid, m in metadata.items()}
        self._by_kind: dict[str, list[str]] = {}
        for pid, m in metadata.items():
            self._by_kind.setdefault(m["kind"], []).append(pid)

    def resolve(self, name: str) -> str:
        """The policy id ``name`` stands for: itself, or the one policy of kind ``name``."""
        if name in self.metadata:
            return name
        ids = self._by_kind.get(name, [])
        if len(ids) == 1:
            return ids[0]
        if ids:
            raise BadRequest("INVALID_ARGUMENT", f"kind {name!r} is several policies: {ids}")
        known = sorted(self.metadata)
        raise BadRequest("NOT_FOUND", f"no policy or kind {name!r}; served: {known}")

    def check(self, pid: str, obs: np.ndarray) -> np.ndarray:
        """``obs`` as a [batch, obs_dim] float32 array, or ``BadRequest``."""
        if obs.dtype != np.float32:
            raise BadRequest("INVALID_ARGUMENT", f"obs: dtype {obs.dtype}, expected float32")
        dim = self.obs_dim[pid]
        if obs.ndim == 1:
            obs = obs[None]
        if obs.ndim != 2 or obs.shape[1] != dim or not 1 <= obs.shape[0] <= MAX_BATCH:
            raise BadRequest(
                "INVALID_ARGUMENT",
                f"obs: shape {tuple(obs.shape)}, expected [{dim}] or [batch, {dim}] "
                f"with 1 <= batch <= {MAX_BATCH}",
            )
        if not np.isfinite(obs).all():
            raise BadRequest("INVALID_ARGUMENT", "obs: holds a NaN or an infinity")
        return obs

    def version(self, pid: str) -> int:
        return int(self.metadata[pid]["weights_version"])


class PolicySet:
    """``act(policy, obs) -> (policy_id, version, action, dist)`` over exported actors."""

    def __init__(self, bundle: Bundle, threads: int = 1):
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        self.catalog = Catalog(bundle.metadata)
        self.sessions = {
            pid: ort.InferenceSession(data, opts, providers=["CPUExecutionProvider"])
            for pid, data in bundle.models.items()
        }

    def run(self, pid: str, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The session's outputs for a checked [batch, obs_dim] array: ``(action, dist)``."""
        action, dist = self.sessions[pid].run(None, {"obs": batch})
        return action, dist

    def act(self, name: str, obs: np.ndarray) -> tuple[str, int, np.ndarray, np.ndarray]:
        """The deterministic actions and distribution parameters of ``obs`` (one
        observation [obs_dim] or a batch [batch, obs_dim]; the answer is shaped alike)."""
        pid = self.catalog.resolve(name)
        action, dist = self.run(pid, self.catalog.check(pid, obs))
        if obs.ndim == 1:
            action, dist = action[0], dist[0]
        return pid, self.catalog.version(pid), action, dist
