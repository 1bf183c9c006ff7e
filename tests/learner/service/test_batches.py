"""``PushEpisodeBatches``: several episodes per message, each checked and counted as
``PushEpisodes`` checks one (127.0.0.1, in this process, no Ray)."""

import grpc
import numpy as np
import pytest

from learner.contract.client import LearnerClient
from learner.contract.wire import encode_batch, encode_episode, parse_batch, to_tensor
from learner.service.validate import all_finite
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


def _swap(data: list[bytes], i: int, edit) -> None:
    """Episode ``i`` of ``data`` re-encoded after ``edit(msg)``."""
    msg = pb.Episode.FromString(data[i])
    edit(msg)
    data[i] = msg.SerializeToString()


def _unknown_policy(m: pb.Episode) -> None:
    m.trajectories[0].policy_id = "nobody"


def _bad_shape(m: pb.Episode) -> None:
    to_tensor(np.zeros((2, 3), np.float32), m.trajectories[0].last_obs)


def _bad_bool(m: pb.Episode) -> None:
    m.trajectories[0].success.data = b"\x02" * len(m.trajectories[0].success.data)


def _not_finite(m: pb.Episode) -> None:
    T = len(m.trajectories[0].rewards.data) // 4
    to_tensor(np.full(T, np.inf, np.float32), m.trajectories[0].rewards)


@pytest.mark.parametrize(
    ("reason", "edit"),
    [
        # every value finite: the batch is taken whole, under one lock, and refused there
        ("unknown_policy", _unknown_policy),
        ("bad_shape", _bad_shape),
        # refused while decoding, or not finite: the batch is taken one episode at a time
        ("bad_bool", _bad_bool),
        ("not_finite", _not_finite),
    ],
)
def test_each_refusal_in_a_batch_keeps_the_episodes_before_it(service, reason, edit):
    core, client, _ = service
    episodes = toy_episodes(core, 5)
    data = _bytes(episodes)
    _swap(data, 3, edit)
    with pytest.raises(grpc.RpcError) as err:
        client.push_batches([_batch(data[:2]), _batch(data[2:])])
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.value.details().startswith(reason)
    s = core.status()
    assert s["episodes_buffered"] == 3 and s["rejected_by_reason"] == {reason: 1}
    assert s["env_steps"] == sum(ep.num_steps for ep in episodes[:3])
    assert s["workers"]["scene-0"]["next_episode_index"] == 3
    assert counts_add_up(s)


def test_all_finite_finds_any_nan_or_infinity_in_a_batch(service):
    core, _, _ = service
    episodes = toy_episodes(core, 6)
    assert all_finite(episodes) and all_finite([])
    for bad in (np.nan, np.inf, -np.inf):
        for column in ("obs", "last_obs", "logp", "rewards", "actions"):
            ep = episodes[4]
            traj = next(iter(ep.trajectories.values()))
            a = traj.column(column).copy()
            if a.dtype.kind != "f":  # discrete actions: int64, nothing to be finite
                continue
            a.reshape(-1)[-1] = bad
            setattr(traj, column, a)
            assert not all_finite(episodes), (bad, column)
            assert all_finite(episodes[:4] + episodes[5:])
            setattr(traj, column, np.zeros_like(a))
    huge = next(iter(episodes[0].trajectories.values()))
    huge.rewards = np.full_like(huge.rewards, 3e38)  # finite, though their sum is not
    assert all_finite(episodes)


def test_packed_episodes_in_a_batch_count_alike_and_a_nan_in_one_stops_there(service):
    core, client, _ = service
    episodes = toy_episodes(core, 6)
    data = [  # packed and tensor episodes side by side in one batch
        encode_episode(ep, "inc", i, packed=i % 2 == 0).SerializeToString()
        for i, ep in enumerate(episodes)
    ]
    reply = client.push_batches([_batch(data[:4])])
    assert (reply.accepted, reply.stale, reply.overflow) == (4, 0, 0)
    assert core.status()["env_steps"] == sum(ep.num_steps for ep in episodes[:4])
    bad = pb.Episode.FromString(data[4])  # packed: obs starts after the int64 actions
    c = bad.trajectories[1].columns
    at = 8 * c.steps + 4
    c.data = c.data[:at] + np.float32(np.nan).tobytes() + c.data[at + 4 :]
    data[4] = bad.SerializeToString()
    with pytest.raises(grpc.RpcError) as err:
        client.push_batches([_batch(data[4:])])
    assert err.value.details().startswith("not_finite")
    s = core.status()
    assert s["episodes_buffered"] == 4 and s["rejected_by_reason"] == {"not_finite": 1}
    assert s["workers"]["scene-0"]["next_episode_index"] == 4
    assert counts_add_up(s)
