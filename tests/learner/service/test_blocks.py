"""``PushEpisodeBlocks``: several episodes of one worker column by column, each taken,
refused and counted as ``PushEpisodes`` takes one (127.0.0.1, in this process, no Ray),
and ``validate.block_fits``, the one-pass check, held to ``validate_episode`` episode by
episode on thousands of mutated blocks and mangled bytes, also through the gRPC door."""

from __future__ import annotations

import random

import grpc
import numpy as np
import pytest

import envs
from learner.algo.factory import make_algorithm
from learner.contract import columns as C
from learner.contract.blocks import decode_block, encode_block, parse_block
from learner.contract.config import TrainConfig
from learner.contract.episode import Episode
from learner.contract.problem import build_problem
from learner.contract.runner import SceneRunner
from learner.contract.stats import SCRIPTED
from learner.contract.wire import WireError, decode_episode, encode_episode
from learner.service.validate import Rejected, block_fits, validate_episode
from protos import mpo_pb2 as pb
from tests.learner.service.conftest import TOKEN
from tests.support.helpers import counts_add_up, toy_episodes

BLOCKS = "/mpo.v1.Learner/PushEpisodeBlocks"
META = (("authorization", f"Bearer {TOKEN}"),)


def _block(episodes, first=0, incarnation="inc") -> pb.EpisodeBlock:
    return encode_block(episodes, incarnation, first)


def _same(a: Episode, b: Episode) -> None:
    assert (a.scene_id, a.worker_id, a.outcome) == (b.scene_id, b.worker_id, b.outcome)
    assert list(a.trajectories) == list(b.trajectories)
    for agent, t in a.trajectories.items():
        u = b.trajectories[agent]
        assert (t.policy_id, t.version) == (u.policy_id, u.version)
        for name in C.ALL_COLUMNS:
            x, y = t.column(name), u.column(name)
            assert x.dtype == y.dtype and x.shape == y.shape, (agent, name)
            assert np.array_equal(x, y), (agent, name)


# -- the wire -------------------------------------------------------------------------
def test_a_block_decodes_to_the_episodes_it_was_made_of(service, usv):
    core, _, _ = service
    toy = toy_episodes(core, 5)
    for episodes in (toy, usv.episodes[:4]):  # Discrete actions, and Box actions
        msg = parse_block(_block(episodes, 7).SerializeToString())
        block = decode_block(msg)
        assert block.indices == [7, 8, 9, 10, 11][: len(episodes)]
        assert [inc for _, inc, _ in block.items] == ["inc"] * len(episodes)
        for (got, _, index), want in zip(block.items, episodes, strict=True):
            _same(got, want)
            single = decode_episode(encode_episode(want, "inc", index, packed=True))
            _same(got, single)  # what PushEpisodes would have taken
        sizes = [  # an episode's size: the bytes of its columns, all agents together
            sum(len(t.columns.data) for t in encode_episode(ep, packed=True).trajectories)
            for ep in episodes
        ]
        assert block.sizes == sizes and min(sizes) > 0
    assert decode_block(parse_block(_block([]).SerializeToString())).items == []


def test_encode_block_refuses_what_one_block_cannot_hold(service):
    core, _, _ = service
    a, b = toy_episodes(core, 2)
    other = Episode(a.scene_id, "someone-else", a.trajectories, a.outcome)
    with pytest.raises(ValueError, match="one worker"):
        encode_block([a, other])
    t = b.trajectories["walker_1"]
    t.obs = t.obs.astype(np.float64)
    with pytest.raises(ValueError, match="layout"):
        encode_block([a, b])


def _agent_data_edit(msg: pb.EpisodeBlock, edit) -> bytes:
    edit(msg.agents[1])
    return msg.SerializeToString()


@pytest.mark.parametrize(
    ("reason", "edit"),
    [
        ("bad_size", lambda a: setattr(a, "data", a.data[:-1])),
        ("bad_size", lambda a: setattr(a, "data", a.data + b"\x00")),
        ("bad_bool", lambda a: setattr(a, "data", a.data[:-1] + b"\x07")),
        ("bad_block", lambda a: a.steps.append(3)),
        ("bad_block", lambda a: a.policy_id.pop()),
        ("bad_shape", lambda a: setattr(a, "obs_dim", -3)),
        ("duplicate_agent", lambda a: setattr(a, "agent", "walker_0")),
    ],
)
def test_a_block_that_does_not_decode_is_refused_whole(service, reason, edit):
    core, _, port = service
    episodes = toy_episodes(core, 4)
    data = _agent_data_edit(_block(episodes), edit)
    with pytest.raises(WireError) as err:
        decode_block(parse_block(data))
    assert err.value.reason == reason
    channel = grpc.insecure_channel(f"127.0.0.1:{port}")
    raw = channel.stream_unary(BLOCKS)
    good = _block(toy_episodes(core, 2, seed=1), 0, "other").SerializeToString()
    with pytest.raises(grpc.RpcError) as rpc:
        raw(iter([data, good]), metadata=META)
    channel.close()
    assert rpc.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert rpc.value.details().startswith(reason)
    s = core.status()
    assert s["rejected_by_reason"] == {reason: 1} and s["episodes_buffered"] == 0
    assert counts_add_up(s)


def test_bytes_that_are_no_block_are_refused(service):
    core, _, port = service
    channel = grpc.insecure_channel(f"127.0.0.1:{port}")
    raw = channel.stream_unary(BLOCKS)
    with pytest.raises(grpc.RpcError) as err:
        raw(iter([b"\xff\xff\xff"]), metadata=META)
    channel.close()
    assert err.value.details().startswith("undecodable")
    assert core.status()["rejected_by_reason"] == {"undecodable": 1}


# -- the service -------------------------------------------------------------------------
def test_blocks_count_like_single_pushes_and_skip_the_episode_checks(service, monkeypatch):
    core, client, _ = service
    episodes = toy_episodes(core, 7)
    checked = []
    original = core._validate
    monkeypatch.setattr(core, "_validate", lambda ep, v: checked.append(ep) or original(ep, v))
    reply = client.push_blocks([_block(episodes[:3]), _block(episodes[3:], 3), _block([])])
    assert (reply.accepted, reply.stale, reply.overflow) == (7, 0, 0)
    assert checked == []  # all of them found fit in one pass a block
    s = core.status()
    assert s["episodes_received"] == 7 and s["episodes_buffered"] == 7
    assert s["env_steps"] == sum(ep.num_steps for ep in episodes)
    assert s["workers"]["scene-0"]["next_episode_index"] == 7
    for got, want in zip(core._buffer, episodes, strict=True):
        _same(got, want)
    client.push_blocks([_block(episodes[3:], 3)])  # re-sent whole: duplicates, not trained twice
    s = core.status()
    assert s["episodes_duplicate"] == 4 and s["episodes_buffered"] == 7
    assert counts_add_up(s)


def _nan_obs(ep: Episode) -> None:
    ep.trajectories["walker_1"].obs = np.full_like(ep.trajectories["walker_1"].obs, np.nan)


def _bad_action(ep: Episode) -> None:
    t = ep.trajectories["walker_0"]
    t.actions = np.full_like(t.actions, 3)  # the walk has 3 actions: 0, 1, 2


def _unknown_policy(ep: Episode) -> None:
    ep.trajectories["walker_0"].policy_id = "nobody"


def _future_version(ep: Episode) -> None:
    ep.trajectories["walker_1"].version = 5


def _bad_end(ep: Episode) -> None:
    t = ep.trajectories["walker_0"]
    t.terminated, t.truncated = np.zeros_like(t.terminated), np.zeros_like(t.truncated)


def _negative_scene(ep: Episode) -> None:
    ep.scene_id = -1


@pytest.mark.parametrize(
    ("reason", "edit"),
    [
        ("not_finite", _nan_obs),
        ("bad_action", _bad_action),
        ("unknown_policy", _unknown_policy),
        ("future_version", _future_version),
        ("bad_episode_end", _bad_end),
        ("bad_scene", _negative_scene),
    ],
)
def test_each_refusal_in_a_block_keeps_the_episodes_before_it(service, reason, edit):
    core, client, _ = service
    episodes = toy_episodes(core, 5)
    edit(episodes[3])
    with pytest.raises(grpc.RpcError) as err:
        client.push_blocks([_block(episodes[:2]), _block(episodes[2:], 2)])
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert err.value.details().startswith(reason)
    s = core.status()
    assert s["episodes_buffered"] == 3 and s["rejected_by_reason"] == {reason: 1}
    assert s["env_steps"] == sum(ep.num_steps for ep in episodes[:3])
    assert s["workers"]["scene-0"]["next_episode_index"] == 3
    assert counts_add_up(s)


def test_an_oversized_episode_in_a_block_is_refused_after_those_before_it(service):
    core, client, _ = service
    episodes = toy_episodes(core, 4)
    big = episodes[2].trajectories["walker_0"]
    T = 5_000  # 3 obs, 1 logp, a reward, an int64 action and 3 flags: 31 bytes a step
    long_ = [np.resize(a, (T, *a.shape[1:])) for a in (big.obs, big.actions, big.logp)]
    big.obs, big.actions, big.logp = long_
    big.rewards = np.zeros(T, np.float32)
    big.terminated, big.success = np.zeros(T, bool), np.zeros(T, bool)
    big.truncated = np.zeros(T, bool)
    big.truncated[-1] = True
    other = episodes[2].trajectories["walker_1"]
    for name in ("obs", "actions", "logp", "rewards", "terminated", "truncated", "success"):
        setattr(other, name, getattr(big, name).copy())
    with pytest.raises(grpc.RpcError) as err:  # two agents of 155 kB: over the 200 kB limit
        client.push_blocks([_block(episodes)])
    assert err.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    assert err.value.details().startswith("too_large")
    s = core.status()
    assert s["episodes_buffered"] == 2 and s["rejected_by_reason"] == {"too_large": 1}
    assert counts_add_up(s)


# -- block_fits against validate_episode ---------------------------------------------
class _Usv:
    def __init__(self):
        cfg = TrainConfig.from_dict({"env": "usv", "eval_episodes": 0})
        self.problem = build_problem(cfg)
        algo = make_algorithm(cfg, self.problem.specs, self.problem.mapping)
        runner = SceneRunner(envs.make("usv"), self.problem.mapping, 0, 0, worker_id="w")
        runner.set_weights(algo.actor_weights(), 0)
        self.episodes = [runner.run_episode() for _ in range(6)]


@pytest.fixture(scope="module")
def usv():
    return _Usv()


def _mutate(rng: random.Random, episodes: list[Episode], specs, mapping) -> None:
    """One to three random changes that keep the block's layout: values, flags, ids,
    versions, scene ids, a trajectory cut short or emptied."""
    for _ in range(rng.randint(1, 3)):
        ep = rng.choice(episodes)
        agent = rng.choice(list(ep.trajectories))
        t = ep.trajectories[agent]
        pid = mapping.policy_for(agent, ep.scene_id)
        kind = rng.randrange(11)
        if kind == 0:  # a value that is not finite
            name = rng.choice([n for n in (C.OBS, C.LOGP, C.REWARDS, C.LAST_OBS, C.ACTIONS)])
            a = t.column(name).copy()
            if a.dtype.kind == "f":
                a.reshape(-1)[rng.randrange(a.size)] = rng.choice([np.nan, np.inf, -np.inf])
                setattr(t, name, a)
        elif kind == 1:  # an action out of range, or at its edge
            a = t.actions.copy()
            if a.dtype.kind == "i":
                a[rng.randrange(len(a))] = rng.choice(
                    [-1, 0, specs[pid].act_dim - 1, specs[pid].act_dim]
                )
            else:
                a[rng.randrange(len(a))] = rng.choice(
                    [1e30, -2.0, 0.5]
                )  # a Box action may be any finite value
            t.actions = a
        elif kind == 2:  # episode ends: cleared, doubled, moved
            end = rng.choice([C.TERMINATED, C.TRUNCATED])
            f = t.column(end).copy()
            f[rng.randrange(len(f))] = rng.random() < 0.5
            setattr(t, end, f)
        elif kind == 3:
            t.policy_id = rng.choice(
                ["nobody", SCRIPTED, f"{pid}@v3", f"{pid}@vx", f"{pid}@v", pid, "scripted:x"]
            )
        elif kind == 4:
            t.version = rng.choice([-1, 0, 1, 2, 3])
        elif kind == 5:
            ep.scene_id = rng.choice([-1, 0, 1, 5])
        elif kind == 6:  # cut short (and so not ended at its last step, mostly)
            n = rng.randrange(len(t) + 1)
            for name in (C.OBS, C.ACTIONS, C.LOGP, C.REWARDS, C.TERMINATED, C.TRUNCATED, C.SUCCESS):
                setattr(t, name, t.column(name)[:n])
        elif kind == 7:  # every agent scripted
            for u in ep.trajectories.values():
                u.policy_id = SCRIPTED
        elif kind == 8:  # an agent's policy swapped for another agent's
            other = rng.choice(list(ep.trajectories))
            t.policy_id = mapping.policy_for(other, ep.scene_id)
        elif kind == 9:  # the success flags: anything goes
            t.success = np.asarray([rng.random() < 0.5 for _ in range(len(t))], bool)
        # kind 10: no change


def _all_fit(block, specs, mapping, version, **allow) -> bool:
    try:
        for ep, _, _ in block.items:
            validate_episode(ep, specs, mapping, version, **allow)
    except Rejected:
        return False
    return True


def _copy(ep: Episode) -> Episode:
    return decode_episode(encode_episode(ep, packed=True))


@pytest.mark.parametrize("scene", ["toy", "usv"])
def test_block_fits_exactly_when_every_episode_fits(service, usv, scene):
    core, _, _ = service
    if scene == "toy":
        base, problem = toy_episodes(core, 6), core.problem
    else:
        base, problem = usv.episodes, usv.problem
    rng = random.Random(f"block-{scene}")
    agreed = {True: 0, False: 0}
    for case in range(1_500):
        episodes = [_copy(ep) for ep in base[: rng.randint(1, len(base))]]
        if case % 4:
            _mutate(rng, episodes, problem.specs, problem.mapping)
        block = decode_block(parse_block(encode_block(episodes, "inc").SerializeToString()))
        allow = {"allow_scripted": rng.random() < 0.5, "allow_snapshots": rng.random() < 0.5}
        version = rng.choice([0, 2])
        want = _all_fit(block, problem.specs, problem.mapping, version, **allow)
        got = block_fits(block, problem.specs, problem.mapping, version, **allow)
        assert got == want, (case, allow, version)
        agreed[want] += 1
    assert min(agreed.values()) > 300  # both answers well represented


@pytest.mark.parametrize("scene", ["toy", "usv"])
def test_mangled_block_bytes_decode_or_are_refused_never_break(service, usv, scene):
    """Random byte flips, cuts and splices of a valid block's bytes: each parses and
    decodes, or fails with ``WireError``; what decodes, ``block_fits`` takes only where
    ``validate_episode`` takes every episode."""
    core, _, _ = service
    if scene == "toy":
        base, problem = toy_episodes(core, 3), core.problem
    else:
        base, problem = usv.episodes[:3], usv.problem
    good = encode_block(base, "inc").SerializeToString()
    rng = random.Random(f"mangle-{scene}")
    outcomes = {"refused": 0, "decoded": 0}
    for _ in range(2_000):
        try:
            block = decode_block(parse_block(_mangle(rng, good)))
        except WireError:
            outcomes["refused"] += 1
            continue
        outcomes["decoded"] += 1
        want = _all_fit(block, problem.specs, problem.mapping, 0)
        assert block_fits(block, problem.specs, problem.mapping, 0) == want
    assert min(outcomes.values()) > 100


def _mangle(rng: random.Random, good: bytes) -> bytes:
    """One to four random byte flips, cuts and splices of ``good``."""
    data = bytearray(good)
    for _ in range(rng.randint(1, 4)):
        how = rng.randrange(3)
        i = rng.randrange(len(data))
        if how == 0:
            data[i] = rng.randrange(256)
        elif how == 1:
            del data[i : i + rng.randint(1, 16)]
        else:
            data[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
    return bytes(data)


def _expected(core, msg: pb.EpisodeBlock | None) -> tuple[int, str | None]:
    """What the door must do with ``msg`` (``None``: bytes that are no block): how many of
    its episodes it takes, and the reason it refuses the next (``None``: it takes all)."""
    if msg is None:
        return 0, "undecodable"
    try:
        block = decode_block(msg)
    except WireError as err:
        return 0, err.reason
    for i, (ep, _, _) in enumerate(block.items):
        if block.sizes[i] > 200_000:
            return i, "too_large"
        try:
            core._validate(ep, False)
        except Rejected as err:
            return i, err.reason
    return len(block.items), None


def test_mangled_blocks_through_the_door_take_exactly_what_fits(service):
    """800 mangled blocks of the toy walk, a call each through gRPC: each call takes exactly
    the episodes before the first one that does not fit (all of them if none), counts that
    one's reason and ends with its status; a block that does not decode is refused whole.
    The counts add up, and the buffer holds only episodes that fit."""
    core, _, port = service
    good = encode_block(toy_episodes(core, 3), "inc").SerializeToString()
    rng = random.Random("door")
    channel = grpc.insecure_channel(f"127.0.0.1:{port}")
    raw = channel.stream_unary(BLOCKS)
    seen = {"all taken": 0, "some taken": 0, "none taken": 0}
    try:
        for case in range(800):
            data = _mangle(rng, good)
            try:
                msg = parse_block(data)
            except WireError:
                msg = None
            if msg is not None:  # a worker of its own: no episode a duplicate of another case's
                msg.worker_id = msg.incarnation = f"w{case}"
                data = msg.SerializeToString()
            taken, reason = _expected(core, msg)
            before = core.status()
            try:
                raw(iter([data]), metadata=META)
                got = None
            except grpc.RpcError as err:
                got = err.details().split(":", 1)[0]
            after = core.status()
            assert got == reason, case
            rejected = after["episodes_rejected"] - before["episodes_rejected"]
            assert rejected == (reason is not None), case
            if reason is not None:
                assert (
                    after["rejected_by_reason"][reason]
                    == before["rejected_by_reason"].get(reason, 0) + 1
                )
            took = (after["episodes_received"] - after["episodes_rejected"]) - (
                before["episodes_received"] - before["episodes_rejected"]
            )
            assert took == taken, case
            n = len(msg.scene_id) if msg is not None else 0
            seen["all taken" if reason is None else "some taken" if taken else "none taken"] += 1
            assert taken <= n
    finally:
        channel.close()
    s = core.status()
    assert counts_add_up(s)
    for ep in core._buffer:
        core._validate(ep, False)  # raises if one that does not fit got in
    assert min(seen.values()) > 20, seen
