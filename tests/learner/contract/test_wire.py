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


# -- packed columns (``Columns``) -------------------------------------------------------
def _trajectory(discrete: bool, T: int = 5, obs_dim: int = 3, act_dim: int = 2):
    from learner.contract.episode import AgentTrajectory

    rng = np.random.default_rng(T)
    ended = np.zeros(T, bool)
    ended[-1] = True
    return AgentTrajectory(
        "a",
        "p",
        4,
        obs=rng.standard_normal((T, obs_dim), dtype=np.float32),
        actions=rng.integers(0, 3, T)
        if discrete
        else rng.standard_normal((T, act_dim), np.float32),
        logp=rng.standard_normal((T, 1 if discrete else act_dim), dtype=np.float32),
        rewards=rng.standard_normal(T, dtype=np.float32),
        terminated=ended,
        truncated=np.zeros(T, bool),
        success=rng.integers(0, 2, T).astype(bool),
        last_obs=rng.standard_normal(obs_dim, dtype=np.float32),
    )


@pytest.mark.parametrize("discrete", [True, False])
def test_packed_columns_follow_the_layout_the_proto_documents(discrete):
    from learner.contract.wire import pack_columns, unpack_columns

    traj = _trajectory(discrete)
    c = pb.Columns()
    assert pack_columns(traj, c)
    T, D = traj.obs.shape
    assert (c.steps, c.obs_dim, c.logp_dim) == (T, D, traj.logp.shape[1])
    assert c.action_dim == (0 if discrete else traj.actions.shape[1])
    # the bytes, in mpo.proto's order, built by hand with the documented dtypes
    order = ("actions", "obs", "last_obs", "logp", "rewards", "terminated", "truncated", "success")
    dtype = {"actions": "<i8" if discrete else "<f4", "terminated": "u1", "truncated": "u1"}
    expected = b"".join(
        traj.column(n).astype(dtype.get(n, "u1" if n == "success" else "<f4")).tobytes()
        for n in order
    )
    assert c.data == expected
    back = pb.Columns.FromString(c.SerializeToString())
    columns, floats = unpack_columns(back)
    for name in order:
        a, b = traj.column(name), columns[name]
        np.testing.assert_array_equal(a, b)
        assert a.dtype == b.dtype and a.shape == b.shape and not b.flags.owndata  # views
    # every float value, in one array: the finiteness check of a batch reads only that
    floats_expected = sum(traj.column(n).size for n in ("obs", "last_obs", "logp", "rewards"))
    assert floats.size == floats_expected + (0 if discrete else traj.actions.size)


def test_packed_episode_round_trip(tmp_path):
    core = toy_core(tmp_path)
    ep = toy_episodes(core, 1)[0]
    msg = pb.Episode.FromString(encode_episode(ep, "inc", 7, packed=True).SerializeToString())
    for m in msg.trajectories:  # one buffer each, no tensors
        assert m.HasField("columns") and not any(m.HasField(n) for n in ("obs", "rewards"))
    assert len(msg.SerializeToString()) < len(encode_episode(ep).SerializeToString())
    floats = []
    back = decode_episode(msg, floats)
    assert len(floats) == len(ep.agents)  # one array of float values per trajectory
    assert back.agents == ep.agents and back.outcome == ep.outcome
    for agent in ep.agents:
        a, b = ep.trajectories[agent], back.trajectories[agent]
        assert (a.policy_id, a.version) == (b.policy_id, b.version)
        for name in ("obs", "actions", "logp", "rewards", "terminated", "truncated", "success"):
            np.testing.assert_array_equal(a.column(name), b.column(name))
            assert a.column(name).dtype == b.column(name).dtype
        np.testing.assert_array_equal(a.last_obs, b.last_obs)
    validate_episode(back, core.problem.specs, core.problem.mapping, core.algo.version)


def test_a_trajectory_that_does_not_fit_the_layout_travels_as_tensors(tmp_path):
    core = toy_core(tmp_path)
    ep = toy_episodes(core, 1)[0]
    odd = ep.trajectories["walker_0"]
    odd.obs = odd.obs.astype(np.float64)  # not the layout's float32
    msg = encode_episode(ep, packed=True)
    first, second = msg.trajectories
    assert not first.HasField("columns") and first.obs.dtype == "float64"
    assert second.HasField("columns")
    with pytest.raises(Rejected) as err:  # the learner says what is wrong, as before
        validate_episode(
            decode_episode(msg), core.problem.specs, core.problem.mapping, core.algo.version
        )
    assert err.value.reason == "bad_dtype"


def _columns(m: pb.Episode) -> pb.Columns:
    return m.trajectories[0].columns


def _packed_bool(m: pb.Episode, value: int) -> None:
    c = _columns(m)
    c.data = c.data[:-1] + bytes([value])  # success, at the last step


@pytest.mark.parametrize(
    "mutate, reason",
    [
        (lambda m: setattr(_columns(m), "data", _columns(m).data[:-1]), "bad_size"),
        (lambda m: setattr(_columns(m), "data", _columns(m).data + b"\x00" * 4), "bad_size"),
        (lambda m: setattr(_columns(m), "obs_dim", _columns(m).obs_dim + 1), "bad_size"),
        (lambda m: setattr(_columns(m), "steps", 2**62), "bad_size"),
        (lambda m: setattr(_columns(m), "logp_dim", -1), "bad_shape"),
        # no step and no byte, but a size whose array numpy refuses even empty
        (lambda m: _columns(m).CopyFrom(pb.Columns(logp_dim=2**62)), "bad_shape"),
        (lambda m: _columns(m).CopyFrom(pb.Columns(action_dim=2**63 - 1)), "bad_shape"),
        (lambda m: _packed_bool(m, 2), "bad_bool"),
        (lambda m: _set(m, 0, "obs", np.zeros((1, 3), np.float32)), "mixed_columns"),
    ],
)
def test_packed_columns_that_do_not_decode(tmp_path, mutate, reason):
    core = toy_core(tmp_path)
    msg = encode_episode(toy_episodes(core, 1)[0], "inc", 0, packed=True)
    mutate(msg)
    with pytest.raises(WireError) as err:
        decode_episode(msg)
    assert err.value.reason == reason
