"""Bad input at the door: 10,000 fuzzed episode messages, drawn by hypothesis from the
categories below (mutations of episodes whose columns travel as tensors, and of episodes
whose columns travel packed, ``Columns``), go through a real gRPC channel on 127.0.0.1
into ``serve()`` over a training toy core, with a valid episode after every tenth. Each
fuzzed message must end its call with the status its category calls for and one counted
reason (which starts the status details); the valid ones must all be accepted and trained
on while it happens.

The messages are drawn first (``derandomize``: the same 10,000 on every run), then sent
one call each: a refused episode ends its call, so one call cannot carry two.
"""

from __future__ import annotations

import functools
import random
import string
import threading
import time
from collections import Counter
from dataclasses import dataclass

import grpc
import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from learner.contract.client import AUTH_HEADER, channel
from learner.contract.wire import DTYPES, MAX_DIMS, encode_episode, to_tensor
from learner.service.server import serve
from learner.service.validate import validate_episode
from protos import mpo_pb2 as pb
from tests.support.helpers import counts_add_up, toy_core, toy_episodes

TOKEN = "fuzz-token"
MAX_BYTES = 8_192  # a toy episode is under 1 kB
FUZZED = 10_000
VALID_EVERY = 10  # a valid episode after every tenth fuzzed one
PUSH = "/mpo.v1.Learner/PushEpisodes"
GOOD = ((AUTH_HEADER, f"Bearer {TOKEN}"),)
BAD = grpc.StatusCode.INVALID_ARGUMENT
FLOAT = ("obs", "logp", "rewards", "last_obs")
FLAGS = ("terminated", "truncated", "success")
COLUMNS = (*FLOAT, "actions", *FLAGS)
# every reason the door can give an INVALID_ARGUMENT for
# (learner.contract.wire, learner.service.validate)
INVALID_REASONS = frozenset(
    {
        "undecodable",
        "bad_dtype",
        "bad_shape",
        "bad_size",
        "bad_bool",
        "duplicate_agent",
        "bad_scene",
        "unknown_agent",
        "missing_agent",
        "no_learner",
        "unknown_policy",
        "wrong_policy",
        "future_version",
        "bad_version",
        "empty",
        "too_long",
        "bad_action",
        "not_finite",
        "bad_episode_end",
        "mixed_columns",
    }
)


@dataclass(frozen=True)
class Case:
    kind: str
    data: bytes
    code: grpc.StatusCode
    reasons: frozenset[str]  # the counted reason must be one of these (most kinds: one)
    header: str | None = f"Bearer {TOKEN}"  # the authorization header; None: none sent


# -- strategies, built once: hypothesis checks each new strategy object when it is drawn
@functools.cache
def ints(lo: int, hi: int) -> st.SearchStrategy[int]:
    return st.integers(lo, hi)


@functools.cache
def pick(options: tuple) -> st.SearchStrategy:
    return st.sampled_from(options)


@functools.cache
def _shapes_but(right: tuple[int, ...]) -> st.SearchStrategy[tuple[int, ...]]:
    return st.lists(ints(0, 12), max_size=3).map(tuple).filter(lambda s: s != right)


@functools.cache
def _bad_ends(T: int) -> st.SearchStrategy[list[bool]]:
    """Done flags of ``T`` steps other than "at the last step only"."""
    only_last = [False] * (T - 1) + [True]
    return st.lists(BOOLS, min_size=T, max_size=T).filter(lambda e: e != only_last)


BOOLS = st.booleans()
PADDING = st.binary(min_size=1, max_size=64)
HUGE_SIDES = st.lists(ints(2**62, 2**63 - 1), min_size=1, max_size=MAX_DIMS - 1)
OUT_OF_RANGE = st.one_of(ints(-(2**63), -1), ints(3, 2**63 - 1))  # Discrete(3) actions
UNKNOWN_DTYPES = st.text(max_size=12).filter(lambda d: d not in DTYPES)
UNKNOWN_POLICIES = st.text(max_size=20).filter(lambda p: p != "walker")
UNKNOWN_AGENTS = st.text(max_size=20).filter(lambda a: a not in ("walker_0", "walker_1"))


# -- mutations of one valid message; each returns the reason it must be refused for ----
def _traj(draw, m: pb.Episode) -> pb.AgentTrajectory:
    return m.trajectories[draw(ints(0, len(m.trajectories) - 1))]


def _array(t: pb.Tensor) -> np.ndarray:
    return np.frombuffer(t.data, np.dtype(t.dtype)).reshape(tuple(t.shape)).copy()


def _wrong_shape(draw, m):
    traj = _traj(draw, m)
    name = draw(pick(tuple(c for c in COLUMNS if c != "rewards")))
    shape = draw(_shapes_but(tuple(getattr(traj, name).shape)))
    to_tensor(np.zeros(shape, np.dtype(getattr(traj, name).dtype)), getattr(traj, name))
    return "bad_shape"


def _wrong_dtype(draw, m):
    t = getattr(_traj(draw, m), draw(pick(COLUMNS)))
    dtype = draw(pick(tuple(sorted(DTYPES - {t.dtype}))))
    to_tensor(np.zeros(tuple(t.shape), dtype), t)
    return "bad_dtype"


def _unknown_dtype(draw, m):
    t = getattr(_traj(draw, m), draw(pick(COLUMNS)))
    t.dtype = draw(UNKNOWN_DTYPES)
    return "bad_dtype"


def _missing_column(draw, m):
    _traj(draw, m).ClearField(draw(pick(COLUMNS)))
    return "bad_dtype"  # an absent tensor has the empty dtype


def _bad_size(draw, m):
    t = getattr(_traj(draw, m), draw(pick(COLUMNS)))
    if draw(BOOLS):
        t.data = t.data[: -draw(ints(1, len(t.data)))]
    else:
        t.data += draw(PADDING)
    return "bad_size"


def _negative_dim(draw, m):
    t = getattr(_traj(draw, m), draw(pick(COLUMNS)))
    t.shape[draw(ints(0, len(t.shape) - 1))] = draw(ints(-(2**63), -1))
    return "bad_shape"


def _too_many_dims(draw, m):
    t = getattr(_traj(draw, m), draw(pick(COLUMNS)))
    t.shape.extend([1] * draw(ints(MAX_DIMS + 1 - len(t.shape), 12)))
    return "bad_shape"


def _huge_dim(draw, m):
    t = getattr(_traj(draw, m), draw(pick(COLUMNS)))
    t.shape[draw(ints(0, len(t.shape) - 1))] = draw(ints(2**20, 2**63 - 1))
    return "bad_size"


def _zero_and_huge_dims(draw, m):
    """No bytes for a shape of no elements whose other sides overflow numpy's size."""
    t = getattr(_traj(draw, m), draw(pick(COLUMNS)))
    huge = draw(HUGE_SIDES)
    t.shape[:] = [0, *huge]
    t.data = b""
    return "bad_shape"


def _not_finite(draw, m):
    t = getattr(_traj(draw, m), draw(pick(FLOAT)))
    a = _array(t)
    bits = draw(ints(0x7F800000, 0x7FFFFFFF)) | (draw(BOOLS) << 31)
    a.flat[draw(ints(0, a.size - 1))] = np.uint32(bits).view(np.float32)  # inf or NaN
    to_tensor(a, t)
    return "not_finite"


def _bad_bool(draw, m):
    t = getattr(_traj(draw, m), draw(pick(FLAGS)))
    data = bytearray(t.data)
    data[draw(ints(0, len(data) - 1))] = draw(ints(2, 255))
    t.data = bytes(data)
    return "bad_bool"


def _bad_action(draw, m):
    t = _traj(draw, m).actions  # the toy walkers' Discrete(3)
    a = _array(t)
    a[draw(ints(0, a.size - 1))] = draw(OUT_OF_RANGE)
    to_tensor(a, t)
    return "bad_action"


def _bad_end(draw, m):
    traj = _traj(draw, m)
    T = traj.rewards.shape[0]
    ended = draw(_bad_ends(T))
    flag, other = ("terminated", "truncated") if draw(BOOLS) else ("truncated", "terminated")
    to_tensor(np.array(ended), getattr(traj, flag))
    to_tensor(np.zeros(T, bool), getattr(traj, other))
    return "bad_episode_end"


def _empty(draw, m):
    traj = _traj(draw, m)
    names = ["rewards"] + (list(COLUMNS) if draw(BOOLS) else [])
    for name in set(names) - {"last_obs"}:
        t = getattr(traj, name)
        to_tensor(np.zeros((0, *t.shape[1:]), np.dtype(t.dtype)), t)
    return "empty"


def _unknown_policy(draw, m):
    _traj(draw, m).policy_id = draw(UNKNOWN_POLICIES)
    return "unknown_policy"


def _unknown_agent(draw, m):
    _traj(draw, m).agent = draw(UNKNOWN_AGENTS)
    return "unknown_agent"


def _missing_agent(draw, m):
    for i in draw(pick(((0,), (1,), (1, 0)))):
        del m.trajectories[i]
    return "missing_agent"


def _duplicate_agent(draw, m):
    twin = _traj(draw, m)
    m.trajectories.add().CopyFrom(twin)
    return "duplicate_agent"


def _future_version(draw, m):
    _traj(draw, m).version = draw(ints(10**6, 2**63 - 1))  # the run is near version 0
    return "future_version"


def _negative_version(draw, m):
    _traj(draw, m).version = draw(ints(-(2**63), -1))
    return "bad_version"


def _negative_scene(draw, m):
    m.scene_id = draw(ints(-(2**63), -1))
    return "bad_scene"


# -- mutations of a packed message (``Columns``) -----------------------------------------
def _packed(draw, m: pb.Episode) -> tuple[pb.AgentTrajectory, pb.Columns]:
    traj = _traj(draw, m)
    return traj, traj.columns


def _layout(c: pb.Columns) -> dict[str, tuple[int, int]]:
    """Byte offset and length of each column of a toy walker's ``Columns`` (Discrete)."""
    T, D, K = c.steps, c.obs_dim, c.logp_dim
    sizes = [("actions", 8 * T), ("obs", 4 * T * D), ("last_obs", 4 * D), ("logp", 4 * T * K)]
    sizes += [("rewards", 4 * T), *((flag, T) for flag in FLAGS)]
    out, at = {}, 0
    for name, n in sizes:
        out[name] = (at, n)
        at += n
    return out


def _packed_bad_size(draw, m):
    _, c = _packed(draw, m)
    if draw(BOOLS):
        c.data = c.data[: -draw(ints(1, len(c.data)))]
    else:
        c.data += draw(PADDING)
    return "bad_size"


def _packed_wrong_size(draw, m):
    """A size that does not fit the bytes: other than the true one, or huge."""
    _, c = _packed(draw, m)
    field = draw(pick(("steps", "obs_dim", "logp_dim")))
    true = getattr(c, field)
    setattr(c, field, draw(st.one_of(ints(true + 1, 2**20), ints(2**40, 2**63 - 1))))
    return "bad_size"


def _packed_negative_size(draw, m):
    _, c = _packed(draw, m)
    setattr(c, draw(pick(("steps", "obs_dim", "action_dim", "logp_dim"))), draw(ints(-(2**63), -1)))
    return "bad_shape"


def _packed_zero_and_huge_sizes(draw, m):
    """No step and no byte, with a size whose array numpy refuses even when empty."""
    _, c = _packed(draw, m)
    c.CopyFrom(pb.Columns(steps=0, data=b""))
    setattr(c, draw(pick(("action_dim", "logp_dim"))), draw(ints(2**62, 2**63 - 1)))
    return "bad_shape"


def _packed_bad_bool(draw, m):
    _, c = _packed(draw, m)
    start, n = _layout(c)[draw(pick(FLAGS))]
    data = bytearray(c.data)
    data[start + draw(ints(0, n - 1))] = draw(ints(2, 255))
    c.data = bytes(data)
    return "bad_bool"


def _packed_not_finite(draw, m):
    _, c = _packed(draw, m)
    start, n = _layout(c)[draw(pick(FLOAT))]
    bits = draw(ints(0x7F800000, 0x7FFFFFFF)) | (draw(BOOLS) << 31)
    at = start + 4 * draw(ints(0, n // 4 - 1))
    c.data = c.data[:at] + np.uint32(bits).view(np.float32).tobytes() + c.data[at + 4 :]
    return "not_finite"


def _packed_bad_action(draw, m):
    _, c = _packed(draw, m)
    start, n = _layout(c)["actions"]
    at = start + 8 * draw(ints(0, n // 8 - 1))
    c.data = c.data[:at] + np.int64(draw(OUT_OF_RANGE)).tobytes() + c.data[at + 8 :]
    return "bad_action"


def _packed_wrong_obs_dim(draw, m):
    """Sizes and bytes that agree, for an observation the walker's policy does not take."""
    _, c = _packed(draw, m)
    T, at = c.steps, _layout(c)
    obs_dim = draw(ints(0, 12).filter(lambda d: d != c.obs_dim))
    start, _ = at["obs"]
    rest, _ = at["logp"]
    head, tail = c.data[:start], c.data[rest:]
    c.obs_dim = obs_dim
    c.data = head + bytes(4 * (T * obs_dim + obs_dim)) + tail
    return "bad_shape"


def _packed_and_tensors(draw, m):
    traj, _ = _packed(draw, m)
    to_tensor(np.zeros(3, np.float32), getattr(traj, draw(pick(COLUMNS))))
    return "mixed_columns"


PACKED_MUTATIONS = {
    f.__name__.lstrip("_"): f
    for f in (
        _packed_bad_size,
        _packed_wrong_size,
        _packed_negative_size,
        _packed_zero_and_huge_sizes,
        _packed_bad_bool,
        _packed_not_finite,
        _packed_bad_action,
        _packed_wrong_obs_dim,
        _packed_and_tensors,
    )
}
MUTATIONS = {
    f.__name__.lstrip("_"): f
    for f in (
        _wrong_shape,
        _wrong_dtype,
        _unknown_dtype,
        _missing_column,
        _bad_size,
        _negative_dim,
        _too_many_dims,
        _huge_dim,
        _zero_and_huge_dims,
        _not_finite,
        _bad_bool,
        _bad_action,
        _bad_end,
        _empty,
        _unknown_policy,
        _unknown_agent,
        _missing_agent,
        _duplicate_agent,
        _future_version,
        _negative_version,
        _negative_scene,
    )
}
RAW = ("truncated", "random_bytes", "too_large", "wrong_token")
KINDS = (*MUTATIONS, *PACKED_MUTATIONS, *RAW)


_TOKEN_TEXT = st.text(string.ascii_letters + string.digits + "-._~+/=", max_size=40)
WRONG_HEADERS = st.one_of(
    st.none(),
    _TOKEN_TEXT,
    _TOKEN_TEXT.map(lambda t: f"Bearer {t}"),
    st.sampled_from([f"bearer {TOKEN}", f"Bearer {TOKEN}x", f"Bearer  {TOKEN}", TOKEN]),
).filter(lambda h: h != f"Bearer {TOKEN}")
RANDOM_BYTES = st.binary(max_size=2048)


def cases(templates: list[pb.Episode], packed: list[pb.Episode]) -> st.SearchStrategy[Case]:
    """One fuzzed message: a kind, then a mutation of a template drawn from ``templates``
    (columns as tensors) or, for the packed kinds, from ``packed`` (columns packed); the
    raw kinds take either."""
    tensors, packed_ones = st.sampled_from(templates), st.sampled_from(packed)
    either = st.sampled_from(templates + packed)

    @st.composite
    def case(draw) -> Case:
        kind = draw(pick(KINDS))
        m = pb.Episode()
        m.CopyFrom(
            draw(
                tensors
                if kind in MUTATIONS
                else packed_ones
                if kind in PACKED_MUTATIONS
                else either
            )
        )
        mutate = MUTATIONS.get(kind) or PACKED_MUTATIONS.get(kind)
        if mutate is not None:
            reason = mutate(draw, m)
            return Case(kind, m.SerializeToString(), BAD, frozenset({reason}))
        data = m.SerializeToString()
        if kind == "truncated":  # cut inside a field, or between two (then a whole agent is gone)
            cut = data[: draw(ints(0, len(data) - 1))]
            return Case(kind, cut, BAD, frozenset({"undecodable", "missing_agent"}))
        if kind == "random_bytes":  # mostly no message; a few parse, and fit no episode
            return Case(kind, draw(RANDOM_BYTES), BAD, INVALID_REASONS)
        if kind == "too_large":  # a padded episode, or random bytes: the size is checked first
            size = draw(ints(MAX_BYTES + 1, 4 * MAX_BYTES))
            if draw(BOOLS):
                m.trajectories[0].outcome += "x" * (size - len(data))
                data = m.SerializeToString()
            else:
                data = random.Random(draw(ints(0, 2**32))).randbytes(size)
            return Case(kind, data, grpc.StatusCode.RESOURCE_EXHAUSTED, frozenset({"too_large"}))
        header = draw(WRONG_HEADERS)
        return Case(
            kind, data, grpc.StatusCode.UNAUTHENTICATED, frozenset({"unauthenticated"}), header
        )

    return case()


def draw_cases(
    templates: list[pb.Episode], packed: list[pb.Episode], n: int, batch: int = 100
) -> list[Case]:
    """``n`` cases, the same ones on every run, ``batch`` to a hypothesis example (one
    example each would spend most of the time in hypothesis's engine)."""
    drawn: list[Case] = []

    @settings(
        max_examples=n // batch,
        deadline=None,
        derandomize=True,
        database=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    @given(st.lists(cases(templates, packed), min_size=batch, max_size=batch))
    def collect(batch_of_cases):
        drawn.extend(batch_of_cases)

    collect()
    return drawn


def _reason(err: grpc.RpcError) -> str:
    return (err.details() or "").split(":", 1)[0]


def test_ten_thousand_fuzzed_messages_are_refused_while_the_learner_trains(tmp_path):
    # room for every valid episode of the test: none can overflow, however slow training is
    core = toy_core(
        tmp_path,
        steps=10**9,
        checkpoint_every=10**6,
        runtime={"max_episode_bytes": MAX_BYTES, "buffer_rounds": 50.0},
    )
    server, port = serve(core, TOKEN, "127.0.0.1", 0, max_episode_bytes=MAX_BYTES)
    chan = channel(f"127.0.0.1:{port}")
    push = chan.stream_unary(PUSH, None, pb.PushSummary.FromString)  # raw bytes go out
    stop = threading.Event()
    trainer = threading.Thread(target=core.train_forever, args=(stop,), daemon=True)
    try:
        episodes = toy_episodes(core, 64, scene_id=0, seed=3)
        templates = [encode_episode(ep, "fuzz", 0) for ep in episodes]
        packed = [encode_episode(ep, "fuzz", 0, packed=True) for ep in episodes]
        assert all(t.HasField("columns") for m in packed for t in m.trajectories)
        fuzz = draw_cases(templates, packed, FUZZED)
        assert len(fuzz) == FUZZED
        kinds = Counter(c.kind for c in fuzz)
        assert set(kinds) == set(KINDS) and min(kinds.values()) >= 100, kinds

        trainer.start()
        wrong, counted = [], Counter()
        accepted = stale = overflow = valid = valid_steps = 0
        versions = []  # the learner's version after each 1,000 fuzzed messages
        for i, case in enumerate(fuzz):
            meta = () if case.header is None else ((AUTH_HEADER, case.header),)
            try:
                push(iter([case.data]), metadata=meta, timeout=30)
                wrong.append((i, case.kind, "accepted"))
            except grpc.RpcError as err:
                reason = _reason(err)
                counted[reason] += 1
                if err.code() != case.code or reason not in case.reasons:
                    wrong.append((i, case.kind, err.code(), err.details()))
            if i % VALID_EVERY == VALID_EVERY - 1:
                ep = episodes[valid % len(episodes)]
                msg = encode_episode(ep, "valid", valid, packed=valid % 2 == 1)
                for traj in msg.trajectories:
                    traj.version = core.algo.version  # acted by the current weights
                reply = push(iter([msg.SerializeToString()]), metadata=GOOD, timeout=30)
                accepted, stale = accepted + reply.accepted, stale + reply.stale
                overflow += reply.overflow
                valid, valid_steps = valid + 1, valid_steps + ep.num_steps
            if i % 1000 == 999:
                versions.append(core.algo.version)
        assert wrong == [], f"{len(wrong)} of {FUZZED} messages, the first: {wrong[:5]}"

        # the trainer takes what is left, down to less than a round
        deadline = time.monotonic() + 60
        while core.status()["buffer_steps"] >= core.cfg.steps_per_round:
            assert time.monotonic() < deadline, "the learner stopped training"
            time.sleep(0.05)
        stop.set()
        trainer.join(timeout=30)
        assert not trainer.is_alive()
        s = core.status()

        # every fuzzed message was counted once, under the reason its status named
        assert s["episodes_rejected"] == FUZZED
        assert s["rejected_by_reason"] == dict(counted)
        assert sum(counted.values()) == FUZZED
        assert counted["too_large"] == kinds["too_large"]
        assert counted["unauthenticated"] == kinds["wrong_token"]
        assert s["episodes_received"] == FUZZED + valid and counts_add_up(s)

        # every valid one was accepted, and trained on unless it waits in the last round
        assert valid == FUZZED // VALID_EVERY
        assert (accepted, stale, overflow) == (valid, 0, 0)
        assert s["episodes_trained"] + s["episodes_buffered"] == valid
        assert s["trained_env_steps"] + s["buffer_steps"] == valid_steps == s["env_steps"]
        assert s["buffer_steps"] < core.cfg.steps_per_round
        # training went on during the fuzz: rounds after its halfway mark, one update each
        assert versions == sorted(versions) and s["version"] > versions[len(versions) // 2 - 1]
        assert s["version"] == core.rounds

        # the buffer holds valid episodes only, and the fuzz left no trace of any worker
        for ep in core._buffer:
            validate_episode(ep, core.problem.specs, core.problem.mapping, core.algo.version)
        assert list(s["workers"]) == ["scene-0"]
        assert s["workers"]["scene-0"]["episodes"] == valid
        assert s["workers"]["scene-0"]["next_episode_index"] == valid
    finally:
        stop.set()
        chan.close()
        core.stop()
        server.stop(grace=0)


def test_a_message_over_grpcs_own_cap_is_refused_uncounted(tmp_path):
    """gRPC refuses a message over twice ``max_episode_bytes`` plus 1 MiB before the service
    sees it: RESOURCE_EXHAUSTED too, but nothing can count it."""
    core = toy_core(tmp_path, runtime={"max_episode_bytes": MAX_BYTES})
    server, port = serve(core, TOKEN, "127.0.0.1", 0, max_episode_bytes=MAX_BYTES)
    chan = channel(f"127.0.0.1:{port}")
    push = chan.stream_unary(PUSH, None, pb.PushSummary.FromString)
    try:
        cap = 2 * MAX_BYTES + (1 << 20)
        for size in (MAX_BYTES + 1, cap, cap + 1, 2 * cap):
            try:
                push(iter([bytes(size)]), metadata=GOOD, timeout=30)
                raise AssertionError(f"{size} bytes accepted")
            except grpc.RpcError as err:
                assert err.code() == grpc.StatusCode.RESOURCE_EXHAUSTED, (size, err)
        s = core.status()
        assert s["rejected_by_reason"] == {"too_large": 2}  # the two within gRPC's cap
        assert s["episodes_received"] == 2
    finally:
        chan.close()
        core.stop()
        server.stop(grace=0)
