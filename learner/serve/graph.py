"""An actor as an ONNX graph: the same products as ``NumpyActor.act(obs, rng,
deterministic=True)``, node for node, and nothing else (no torch, no Ray).

    input   obs     float32 [batch, obs_dim]
    output  action  the deterministic action:
                    gaussian       float32 [batch, act_dim]  the mean (unsquashed: the env
                                   clips it to its bounds, as it clips the numpy actor's)
                    categorical    int64   [batch]           argmax of the logits (first of ties)
                    deterministic  float32 [batch, act_dim]  low + (tanh(out) + 1) / 2 (high - low)
    output  dist    the distribution parameters:
                    gaussian       float32 [batch, 2 act_dim]  mean, then log_std
                    categorical    float32 [batch, n]          the logits
                    deterministic  float32 [batch, act_dim]    the pre-tanh output

Hidden layers are ``tanh(x @ w + b)``, the output layer ``x @ w + b`` (``w`` of shape
[in, out], as ``ActorWeights`` holds it).
"""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from learner.contract.inference import HEADS, ActorWeights

OPSET = 17
INPUT = "obs"
OUTPUTS = ("action", "dist")


def dist_layout(head: str) -> str:
    """What the ``dist`` output holds, in words (also written into the metadata)."""
    return {
        "gaussian": "mean[act_dim], log_std[act_dim]",
        "categorical": "logits[n]",
        "deterministic": "pre_tanh[act_dim]",
    }[head]


def actor_graph(weights: ActorWeights, metadata: dict[str, str] | None = None) -> onnx.ModelProto:
    """The ONNX model of ``weights``; ``metadata`` goes into ``metadata_props``."""
    if weights.head not in HEADS:
        raise ValueError(f"actor head: unknown {weights.head!r}; known: {HEADS}")
    a = weights.arrays
    n = weights.num_layers
    inits: list[TensorProto] = []
    nodes: list[onnx.NodeProto] = []

    def const(name: str, value) -> str:
        inits.append(numpy_helper.from_array(np.asarray(value, np.float32), name))
        return name

    x = INPUT
    for i in range(n):
        w, b = const(f"w{i}", a[f"w{i}"]), const(f"b{i}", a[f"b{i}"])
        nodes.append(helper.make_node("MatMul", [x, w], [f"mm{i}"]))
        out = f"h{i}" if i < n - 1 else "out"
        nodes.append(helper.make_node("Add", [f"mm{i}", b], [f"lin{i}" if i < n - 1 else out]))
        if i < n - 1:
            nodes.append(helper.make_node("Tanh", [f"lin{i}"], [out]))
        x = out
    act_dim = int(np.asarray(a[f"b{n - 1}"]).shape[0])

    if weights.head == "gaussian":
        log_std = const("log_std", a["log_std"])
        nodes += [
            helper.make_node("Identity", ["out"], ["action"]),
            helper.make_node("Shape", ["out"], ["out_shape"]),
            helper.make_node("Expand", [log_std, "out_shape"], ["log_std_b"]),
            helper.make_node("Concat", ["out", "log_std_b"], ["dist"], axis=1),
        ]
        action_type, action_shape, dist_dim = TensorProto.FLOAT, ["batch", act_dim], 2 * act_dim
    elif weights.head == "categorical" or "low" not in a:
        nodes += [
            helper.make_node("ArgMax", ["out"], ["action"], axis=1, keepdims=0),
            helper.make_node("Identity", ["out"], ["dist"]),
        ]
        action_type, action_shape, dist_dim = TensorProto.INT64, ["batch"], act_dim
    else:  # deterministic Box (MADDPG): tanh squashed into the bounds
        low, high = np.asarray(a["low"], np.float32), np.asarray(a["high"], np.float32)
        const("low", low)
        const("span", high - low)
        const("one", 1.0)
        const("half", 0.5)
        nodes += [
            helper.make_node("Tanh", ["out"], ["t"]),
            helper.make_node("Add", ["t", "one"], ["t1"]),
            helper.make_node("Mul", ["t1", "half"], ["t2"]),
            helper.make_node("Mul", ["t2", "span"], ["t3"]),
            helper.make_node("Add", ["low", "t3"], ["action"]),
            helper.make_node("Identity", ["out"], ["dist"]),
        ]
        action_type, action_shape, dist_dim = TensorProto.FLOAT, ["batch", act_dim], act_dim

    obs_dim = int(np.asarray(a["w0"]).shape[0])
    graph = helper.make_graph(
        nodes,
        "actor",
        [helper.make_tensor_value_info(INPUT, TensorProto.FLOAT, ["batch", obs_dim])],
        [
            helper.make_tensor_value_info("action", action_type, action_shape),
            helper.make_tensor_value_info("dist", TensorProto.FLOAT, ["batch", dist_dim]),
        ],
        inits,
    )
    model = helper.make_model(
        graph, producer_name="mpo-marl", opset_imports=[helper.make_opsetid("", OPSET)]
    )
    model.ir_version = 8  # readable by onnxruntime >= 1.10
    helper.set_model_props(model, dict(metadata or {}))
    onnx.checker.check_model(model)
    return model
