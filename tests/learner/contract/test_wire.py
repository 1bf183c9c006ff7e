"""Episodes and weights survive the wire; bad messages are refused with a reason."""

import numpy as np
import pytest

from learner.contract.wire import (
    WireError,
    decode_episode,
    decode_weights,
    encode_episode,
    encode_weights,
    parse_episode,
)
from learner.service.validate import Rejected, validate_episode
from protos import mpo_pb2 as pb
from tests.support.helpers import toy_core, toy_episodes


def test_episode_round_trip(tmp_path):
    core = toy_core(tmp_path)
    ep = toy_episodes(core, 1)[0]
    msg = pb.Episode.FromString(encode_episode(ep, "inc", 7).SerializeToString())
    assert (msg.incarnation, msg.episode_index) == ("inc", 7)
    back = decode_episode(msg)
    assert back.agents == ep.agents and back.outcome == ep.outcome
    for agent in ep.agents:
        a, b = ep.trajectories[agent], back.trajectories[agent]
        assert (a.policy_id, a.version) == (b.policy_id, b.version)
        for name in (
            "obs",
            "actions",
            "logp",
            "rewards",
            "terminated",
            "truncated",
            "success",
            "last_obs",
        ):
            np.testing.assert_array_equal(a.column(name), b.column(name))
            assert a.column(name).dtype == b.column(name).dtype
    validate_episode(back, core.problem.specs, core.problem.mapping, core.algo.version)


def test_weights_round_trip(tmp_path):
    core = toy_core(tmp_path)
    weights = core.algo.actor_weights()
    version, back, done = decode_weights(
        pb.Weights.FromString(encode_weights(3, weights, True).SerializeToString())
    )
    assert version == 3 and done
    for pid, w in weights.items():
        assert back[pid].head == w.head
        for name, array in w.arrays.items():
            np.testing.assert_array_equal(back[pid].arrays[name], array)


def _no_bytes(t: pb.Tensor, shape: list[int]) -> None:
    t.shape[:] = shape
    t.data = b""


def _set_bytes(t: pb.Tensor, value: int) -> None:
    t.data = bytes([value]) * len(t.data)


def test_bytes_that_are_no_episode(tmp_path):
    _, msg = _msg(tmp_path)
    data = msg.SerializeToString()
    assert parse_episode(data) == msg
    for bad in (data[: len(data) // 2], b"\xff\xff\xff"):
        with pytest.raises(WireError) as err:
            parse_episode(bad)
        assert err.value.reason == "undecodable"


def _msg(tmp_path):
    core = toy_core(tmp_path)
    return core, encode_episode(toy_episodes(core, 1)[0], "inc", 0)


@pytest.mark.parametrize(
    "mutate, reason",
    [
        (
            lambda m: setattr(m.trajectories[0].obs, "data", m.trajectories[0].obs.data[:-3]),
            "bad_size",
        ),
        (lambda m: setattr(m.trajectories[0].rewards, "dtype", "complex128"), "bad_dtype"),
        (lambda m: m.trajectories[0].obs.shape.__setitem__(0, -1), "bad_shape"),
        (lambda m: m.trajectories.append(m.trajectories[0]), "duplicate_agent"),
        # numpy refuses the size of this shape, though it holds no element
        (lambda m: _no_bytes(m.trajectories[0].obs, [0, 2**62, 2**62]), "bad_shape"),
        (lambda m: _set_bytes(m.trajectories[0].terminated, 2), "bad_bool"),
    ],
)
def test_undecodable(tmp_path, mutate, reason):
    _, msg = _msg(tmp_path)
    mutate(msg)
    with pytest.raises(WireError) as err:
        decode_episode(msg)
    assert err.value.reason == reason


def _set(msg, agent_index, name, array):
    from learner.contract.wire import to_tensor

    to_tensor(np.asarray(array), getattr(msg.trajectories[agent_index], name))


def _never_ends(msg):
    T = len(msg.trajectories[0].rewards.data) // 4
    _set(msg, 0, "terminated", np.zeros(T, bool))
    _set(msg, 0, "truncated", np.zeros(T, bool))


@pytest.mark.parametrize(
    "mutate, reason",
    [
        (lambda m: setattr(m.trajectories[0], "policy_id", "nobody"), "unknown_policy"),
        (lambda m: setattr(m.trajectories[0], "agent", "walker_9"), "unknown_agent"),
        (lambda m: m.trajectories.pop(), "missing_agent"),
        (lambda m: setattr(m.trajectories[0], "version", 99), "future_version"),
        (lambda m: setattr(m.trajectories[0], "version", -4), "bad_version"),
        (lambda m: setattr(m, "scene_id", -1), "bad_scene"),
        (
            lambda m: _set(
                m,
                0,
                "obs",
                np.full((len(m.trajectories[0].rewards.data) // 4, 3), np.nan, np.float32),
            ),
            "not_finite",
        ),
        (lambda m: _set(m, 0, "last_obs", np.zeros(5, np.float32)), "bad_shape"),
        (lambda m: _set(m, 0, "rewards", np.zeros(0, np.float32)), "empty"),
        (
            lambda m: _set(
                m, 0, "actions", np.full(len(m.trajectories[0].rewards.data) // 4, 7, np.int64)
            ),
            "bad_action",
        ),
        (
            lambda m: _set(
                m, 0, "actions", np.zeros(len(m.trajectories[0].rewards.data) // 4, np.float32)
            ),
            "bad_dtype",
        ),
        (lambda m: _never_ends(m), "bad_episode_end"),
    ],
)
def test_rejected_at_the_door(tmp_path, mutate, reason):
    core, msg = _msg(tmp_path)
    mutate(msg)
    ep = decode_episode(msg)
    with pytest.raises(Rejected) as err:
        validate_episode(ep, core.problem.specs, core.problem.mapping, core.algo.version)
    assert err.value.reason == reason
