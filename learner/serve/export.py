"""``mpo export``: a run's actors as ONNX files, one per policy, that need neither
torch nor this repository to run.

    <out>/export.json          the index: env, weights version, the policies and their files
    <out>/<policy>.onnx        the actor (``learner.serve.graph``), metadata in metadata_props
    <out>/<policy>.json        the same metadata, for readers without onnx

The metadata of a policy: ``policy_id``, ``kind``, ``head``, ``obs_space`` and
``action_space`` (JSON), ``weights_version``, ``env``, ``env_version``, ``env_config``,
``algo``, ``obs_normalization`` (``"none"``: the actors of this project read the raw
observation, so there is nothing to fold in) and ``outputs`` (what ``dist`` holds).
Values in ``metadata_props`` are strings: the JSON of each value.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import onnx
import yaml

import envs
from learner.contract.mapping import PolicySpec
from learner.eval.matchup import Side, load_side
from learner.serve.graph import actor_graph, dist_layout
from learner.service.rundir import atomic_write_bytes

INDEX = "export.json"
FORMAT = 1


def space_to_json(space: gym.spaces.Space) -> dict[str, Any]:
    """A Box or Discrete space as JSON; unbounded Box limits are ``null``."""
    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, gym.spaces.Box):

        def bound(values: np.ndarray) -> list:
            return [float(v) if math.isfinite(v) else None for v in values.reshape(-1)]

        return {
            "type": "Box",
            "shape": [int(d) for d in space.shape],
            "dtype": str(space.dtype),
            "low": bound(space.low),
            "high": bound(space.high),
        }
    raise ValueError(f"export: cannot describe a {type(space).__name__} space")


def policy_metadata(
    spec: PolicySpec, head: str, side: Side, env_version: Any, run: str
) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "policy_id": spec.policy_id,
        "kind": spec.kind,
        "head": head,
        "obs_space": space_to_json(spec.obs_space),
        "action_space": space_to_json(spec.action_space),
        "weights_version": side.version,
        "env": side.env,
        "env_version": env_version,
        "env_config": side.env_config,
        "algo": side.algo,
        "run": run,
        "obs_normalization": "none",
        "inputs": {"obs": ["batch", spec.obs_dim]},
        "outputs": {"action": "deterministic action", "dist": dist_layout(head)},
    }


def export_run(source: str | Path, out: Path) -> dict[str, Any]:
    """Export every policy of ``source`` (a run directory or a checkpoint in one) to
    ``out``; returns the index (also written as ``out/export.json``)."""
    from learner.contract.config import TrainConfig
    from learner.contract.problem import build_problem

    side = load_side(str(source))
    run = Path(source) if Path(source).is_dir() else Path(source).parent.parent
    cfg = TrainConfig.from_dict(yaml.safe_load((run / "config.yaml").read_text()))
    specs = build_problem(cfg).specs
    env = envs.make(cfg.env, **cfg.env_config)
    env_version = env.metadata.get("version", env.metadata.get("name"))
    env.close()
    out.mkdir(parents=True, exist_ok=True)
    index: dict[str, Any] = {
        "format": FORMAT,
        "env": side.env,
        "env_version": env_version,
        "weights_version": side.version,
        "run": run.name,
        "policies": {},
    }
    for pid, weights in side.weights.items():
        meta = policy_metadata(specs[pid], weights.head, side, env_version, run.name)
        model = actor_graph(weights, {k: json.dumps(v) for k, v in meta.items()})
        atomic_write_bytes(out / f"{pid}.onnx", model.SerializeToString(), mode=0o644)
        atomic_write_bytes(out / f"{pid}.json", json.dumps(meta, indent=2).encode(), mode=0o644)
        index["policies"][pid] = {"kind": meta["kind"], "file": f"{pid}.onnx"}
    atomic_write_bytes(out / INDEX, json.dumps(index, indent=2).encode(), mode=0o644)
    return index


def read_metadata(model_path: Path) -> dict[str, Any]:
    """The metadata an exported ONNX file carries (decoded from its ``metadata_props``)."""
    model = onnx.load(str(model_path), load_external_data=False)
    return {p.key: json.loads(p.value) for p in model.metadata_props}
