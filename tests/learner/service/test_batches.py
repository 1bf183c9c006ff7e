"""``PushEpisodeBatches``: several episodes per message, each checked and counted as
``PushEpisodes`` checks one (127.0.0.1, in this process, no Ray)."""

import grpc
import numpy as np
import pytest

from learner.contract.client import LearnerClient
from learner.contract.wire import encode_batch, encode_episode, parse_batch, to_tensor
from protos import mpo_pb2 as pb
from tests.learner.service.conftest import TOKEN
from tests.support.helpers import counts_add_up, toy_episodes


def _bytes(episodes, start=0, incarnation="inc"):
    return [
        encode_episode(ep, incarnation, start + i).SerializeToString()
        for i, ep in enumerate(episodes)
    ]


def _batch(data: list[bytes]) -> pb.EpisodeBatch:
    return pb.EpisodeBatch(episodes=data)


def test_batches_count_like_single_pushes(service):
    core, client, _ = service
    episodes = toy_episodes(core, 7)
    data = _bytes(episodes)
    reply = client.push_batches([_batch(data[:3]), _batch(data[3:]), _batch([])])
    assert (reply.accepted, reply.stale, reply.overflow) == (7, 0, 0)
    s = core.status()
    assert s["episodes_received"] == 7 and s["episodes_buffered"] == 7
    assert s["env_steps"] == sum(ep.num_steps for ep in episodes)
    assert s["workers"]["scene-0"]["next_episode_index"] == 7
    # a batch re-sent whole: every episode in it a duplicate, none trained twice
    client.push_batches([_batch(data[3:])])
    s = core.status()
    assert s["episodes_duplicate"] == 4 and s["episodes_buffered"] == 7
    assert counts_add_up(s)


def test_a_bad_episode_ends_the_call_and_the_ones_before_it_stand(service):
    core, client, _ = service
    episodes = toy_episodes(core, 4)
    data = _bytes(episodes)
    bad = encode_episode(episodes[2], "inc", 2)
    T = len(episodes[2].trajectories["walker_0"])
    to_tensor(np.full((T, 3), np.nan, np.float32), bad.trajectories[0].obs)
    data[2] = bad.SerializeToString()
    with pytest.raises(grpc.RpcError) as err:
        client.push_batches([_batch(data)])
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.value.details().startswith("not_finite")
    s = core.status()
    assert s["episodes_buffered"] == 2  # episodes 0 and 1; 3 came after the refusal
    assert s["rejected_by_reason"] == {"not_finite": 1}
    assert s["workers"]["scene-0"]["next_episode_index"] == 2
    assert counts_add_up(s)


def test_undecodable_batch_and_episode_bytes_are_refused(service):
    core, client, port = service
    good = _bytes(toy_episodes(core, 1))
    channel = grpc.insecure_channel(f"127.0.0.1:{port}")
    raw = channel.stream_unary("/mpo.v1.Learner/PushEpisodeBatches")  # bytes as they are
    meta = (("authorization", f"Bearer {TOKEN}"),)
    with pytest.raises(grpc.RpcError) as err:
        raw(iter([b"\xff\xff\xff"]), metadata=meta)
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.value.details().startswith("undecodable")
    with pytest.raises(grpc.RpcError) as err:  # a batch of one truncated episode
        raw(iter([encode_batch([good[0][:-7]])]), metadata=meta)
    assert err.value.details().startswith("undecodable")
    channel.close()
    s = core.status()
    assert s["rejected_by_reason"] == {"undecodable": 2}
    assert s["episodes_buffered"] == 0


def test_oversized_episode_in_a_batch_and_wrong_token(service):
    core, client, port = service
    ep = toy_episodes(core, 1)[0]
    big = encode_episode(ep, "inc", 0)
    big.trajectories[0].outcome = "x" * 250_000  # over the 200 kB limit per episode
    with pytest.raises(grpc.RpcError) as err:
        client.push_batches([_batch([big.SerializeToString()])])
    assert err.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    intruder = LearnerClient(f"127.0.0.1:{port}", "not-the-token")
    with pytest.raises(grpc.RpcError) as err:
        intruder.push_batches([_batch(_bytes([ep]))])
    assert err.value.code() == grpc.StatusCode.UNAUTHENTICATED
    intruder.close()
    s = core.status()
    assert s["rejected_by_reason"] == {"too_large": 1, "unauthenticated": 1}
    assert s["episodes_buffered"] == 0


def test_parse_batch_round_trip():
    data = [b"", b"\x08\x01", b"abc"]
    assert list(parse_batch(encode_batch(data)).episodes) == data
