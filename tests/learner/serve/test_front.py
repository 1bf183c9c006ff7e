"""The gRPC front of ``mpo serve`` in process, over a ``PolicySet`` (no Ray): the token,
malformed observations, unknown policies, and the health service while up and draining."""

from __future__ import annotations

import threading
import time

import grpc
import numpy as np
import pytest

from learner.contract.client import AUTH_HEADER
from learner.serve.front import ActFront
from learner.serve.graph import actor_graph
from learner.serve.policies import Bundle, PolicySet
from learner.serve.remote import PolicyClient
from protos import mpo_pb2 as pb
from protos import serve_pb2 as spb
from tests.learner.serve.test_graph import trained_like_actor

TOKEN = "s3cret"


def bundle() -> Bundle:
    models, meta = {}, {}
    for pid, env, kind in (("attacker", "usv", "attacker"), ("blue_striker", "soccer", "striker")):
        w = trained_like_actor(env, pid)
        dim = w.arrays["w0"].shape[0]
        models[pid] = actor_graph(w).SerializeToString()
        meta[pid] = {"kind": kind, "weights_version": 7, "obs_space": {"shape": [dim]}}
    return Bundle(models, meta)


@pytest.fixture
def front():
    policies = PolicySet(bundle())
    server = ActFront(policies.catalog, policies.run, TOKEN).start()
    client = PolicyClient(f"127.0.0.1:{server.port}", TOKEN)
    yield server, client, policies
    client.close()
    server.drain(linger=0.0, grace=0.0)


def raw_act(client: PolicyClient, obs: pb.Tensor, policy="attacker", metadata=None):
    req = spb.ActRequest(policy=policy, obs=obs)
    return client.stub.Act(req, metadata=client.metadata if metadata is None else metadata)


def code_of(call) -> grpc.StatusCode:
    with pytest.raises(grpc.RpcError) as err:
        call()
    return err.value.code()


def still_serves(client: PolicyClient) -> bool:
    action, _ = client.act("attacker", np.zeros(13, np.float32))
    return action.shape == (2,)


def test_act_one_observation_and_a_batch(front):
    _, client, policies = front
    obs = np.random.default_rng(0).standard_normal((64, 13)).astype(np.float32)
    action, dist = client.act("attacker", obs)
    expected, _ = policies.run("attacker", obs)
    np.testing.assert_array_equal(action, expected)
    assert dist.shape == (64, 4)
    one, one_dist = client.act("attacker", obs[3])
    assert one.shape == (2,) and one_dist.shape == (4,)
    np.testing.assert_allclose(one, expected[3], atol=1e-6)
    kick, logits = client.act(
        "striker", np.zeros(policies.catalog.obs_dim["blue_striker"], np.float32)
    )
    assert kick.dtype == np.int64 and kick.shape == () and logits.shape == (7,)
    reply = raw_act(client, pb.Tensor(dtype="float32", shape=[13], data=bytes(52)))
    assert reply.policy_id == "attacker" and reply.weights_version == 7


def test_wrong_and_missing_tokens_are_refused(front):
    _, client, _ = front
    obs = pb.Tensor(dtype="float32", shape=[13], data=bytes(52))
    for metadata in ((), ((AUTH_HEADER, "Bearer wrong"),), ((AUTH_HEADER, TOKEN),)):
        assert code_of(lambda m=metadata: raw_act(client, obs, metadata=m)) == (
            grpc.StatusCode.UNAUTHENTICATED
        )
    assert still_serves(client)


@pytest.mark.parametrize(
    "tensor",
    [
        pb.Tensor(dtype="float32", shape=[12], data=bytes(48)),  # obs_dim 13 expected
        pb.Tensor(dtype="float32", shape=[2, 3, 13], data=bytes(312)),  # three dims
        pb.Tensor(dtype="float32", shape=[0, 13], data=b""),  # an empty batch
        pb.Tensor(dtype="float64", shape=[13], data=bytes(104)),  # not float32
        pb.Tensor(dtype="int64", shape=[13], data=bytes(104)),
        pb.Tensor(dtype="complex64", shape=[13], data=bytes(104)),  # no wire dtype
        pb.Tensor(dtype="float32", shape=[13], data=bytes(51)),  # bytes do not fit
        pb.Tensor(dtype="float32", shape=[13], data=np.full(13, np.nan, np.float32).tobytes()),
        pb.Tensor(
            dtype="float32",
            shape=[2, 13],
            data=np.r_[np.zeros(25), np.inf].astype(np.float32).tobytes(),
        ),
    ],
    ids=["dim", "rank", "empty", "float64", "int64", "dtype", "size", "nan", "inf"],
)
def test_a_malformed_observation_is_invalid_argument_and_the_server_serves_on(front, tensor):
    _, client, _ = front
    assert code_of(lambda: raw_act(client, tensor)) == grpc.StatusCode.INVALID_ARGUMENT
    assert still_serves(client)
    assert client.status() == "SERVING"


def test_unknown_policy_is_not_found(front):
    _, client, _ = front
    obs = pb.Tensor(dtype="float32", shape=[13], data=bytes(52))
    assert code_of(lambda: raw_act(client, obs, policy="goalie")) == grpc.StatusCode.NOT_FOUND
    assert still_serves(client)


def test_health_serving_while_up_not_serving_while_draining(front):
    server, client, _ = front
    assert client.status() == "SERVING"
    assert client.status("mpo.v1.Policy") == "SERVING"
    no_token = PolicyClient(f"127.0.0.1:{server.port}", "")
    assert no_token.status() == "SERVING"  # probes carry no token
    drain = threading.Thread(target=server.drain, kwargs={"linger": 1.5, "grace": 1.0})
    drain.start()
    deadline = time.monotonic() + 1.0
    while client.status() == "SERVING" and time.monotonic() < deadline:
        time.sleep(0.01)
    assert client.status() == "NOT_SERVING"
    assert client.status("mpo.v1.Policy") == "NOT_SERVING"
    assert still_serves(client)  # calls still answered while the probes take it out
    drain.join()
    assert server.wait(0)
    assert code_of(lambda: client.status(timeout=1.0)) == grpc.StatusCode.UNAVAILABLE
    no_token.close()


def test_list_policies_gives_each_ones_metadata(front):
    _, client, _ = front
    reply = client.stub.ListPolicies(spb.ListPoliciesRequest(), metadata=client.metadata)
    kinds = {p.policy_id: p.kind for p in reply.policies}
    assert kinds == {"attacker": "attacker", "blue_striker": "striker"}
    assert '"weights_version": 7' in reply.policies[0].metadata_json
