"""Episodes and weights to and from the protobuf messages of ``protos/mpo.proto``.

Arrays travel as raw little-endian bytes with dtype and shape; a trajectory's eight
columns travel either so, one ``Tensor`` each, or packed in one buffer (``Columns``: four
sizes and the bytes, no per-array header), which is cheaper at both ends. Decoding checks
that the bytes parse as the message, that they fit the declared dtype and shape (a
truncated or padded array is refused) and that a bool array holds only 0 and 1; the
arrays are views of the message's bytes, not copies. Whether an episode fits a policy
is ``learner.service.validate``'s job.
"""

from __future__ import annotations

import math

import numpy as np
from google.protobuf.message import DecodeError

from learner.contract import columns as C
from learner.contract.episode import AgentTrajectory, Episode
from learner.contract.inference import ActorWeights
from protos import mpo_pb2 as pb

DTYPES = {"float32", "float64", "int64", "int32", "bool", "uint8"}
LITTLE = {name: np.dtype(name).newbyteorder("<") for name in DTYPES}  # the wire's byte order
BOOL = LITTLE["bool"]  # compared by identity: comparing a dtype with ``np.bool_`` is slow
F32, I64 = LITTLE["float32"], LITTLE["int64"]
MAX_DIMS = 4
FLOAT_COLUMNS = (C.OBS, C.LAST_OBS, C.LOGP, C.REWARDS, C.ACTIONS)  # checked finite if float


class WireError(ValueError):
    """A message that cannot be decoded; ``reason`` is a short counted label."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def to_tensor(array: np.ndarray, out: pb.Tensor | None = None) -> pb.Tensor:
    a = np.asarray(array)
    if a.dtype.byteorder == ">":
        a = a.astype(a.dtype.newbyteorder("<"))
    t = out if out is not None else pb.Tensor()
    t.dtype = a.dtype.name
    t.shape[:] = a.shape
    t.data = np.ascontiguousarray(a).tobytes()
    return t


def from_tensor(t: pb.Tensor, name: str = "tensor") -> np.ndarray:
    """The array of ``t``: a view of its bytes (no copy), after checking its dtype, shape
    and size, and that bool bytes are 0 or 1."""
    dtype = LITTLE.get(t.dtype)
    if dtype is None:
        raise WireError("bad_dtype", f"{name}: dtype {t.dtype!r} is not one of {sorted(DTYPES)}")
    shape = tuple(t.shape)
    if len(shape) > MAX_DIMS or (shape and min(shape) < 0):
        raise WireError("bad_shape", f"{name}: shape {shape} is not a valid array shape")
    data = t.data
    if math.prod(shape) * dtype.itemsize != len(data):
        raise WireError(
            "bad_size",
            f"{name}: {len(data)} bytes do not hold shape {shape} of {t.dtype}",
        )
    if dtype is BOOL and data.translate(None, b"\x00\x01"):  # a byte besides 0 and 1
        raise WireError("bad_bool", f"{name}: bool bytes must be 0 or 1")
    try:  # numpy refuses a shape whose size overflows, even one with a zero in it
        return np.frombuffer(data, dtype=dtype).reshape(shape)
    except ValueError as err:
        raise WireError("bad_shape", f"{name}: shape {shape}: {err}") from err


# -- episodes -----------------------------------------------------------------
def encode_episode(
    ep: Episode, incarnation: str = "", episode_index: int = 0, packed: bool = False
) -> pb.Episode:
    """The ``Episode`` message of ``ep``: each trajectory's columns as one ``Tensor`` each,
    or with ``packed`` in one ``Columns`` buffer where they fit its layout (``pack_columns``;
    one that does not, a float64 observation say, travels as tensors, for the learner to
    refuse with its reason)."""
    msg = pb.Episode(
        scene_id=ep.scene_id,
        worker_id=ep.worker_id,
        incarnation=incarnation,
        episode_index=episode_index,
    )
    for agent, traj in ep.trajectories.items():
        m = msg.trajectories.add(
            agent=agent,
            policy_id=traj.policy_id,
            version=traj.version,
            outcome=ep.outcome.get(agent, ""),
        )
        if packed and pack_columns(traj, m.columns):
            continue
        for name in C.ALL_COLUMNS:
            to_tensor(traj.column(name), getattr(m, name))
    return msg


def pack_columns(traj: AgentTrajectory, out: pb.Columns) -> bool:
    """Fill ``out`` with ``traj``'s columns in ``Columns``' layout; ``False`` (``out``
    untouched) if one of them has another dtype or a shape that does not fit."""
    rewards, obs, last_obs, logp, actions = (
        traj.rewards,
        traj.obs,
        traj.last_obs,
        traj.logp,
        traj.actions,
    )
    flags = (traj.terminated, traj.truncated, traj.success)
    if rewards.dtype != F32 or rewards.ndim != 1:
        return False
    T = rewards.shape[0]
    if obs.dtype != F32 or obs.ndim != 2 or obs.shape[0] != T:
        return False
    if last_obs.dtype != F32 or last_obs.shape != obs.shape[1:]:
        return False
    if logp.dtype != F32 or logp.ndim != 2 or logp.shape[0] != T:
        return False
    if any(f.dtype != BOOL or f.shape != (T,) for f in flags):
        return False
    if actions.dtype == I64 and actions.shape == (T,):
        action_dim = 0
    elif (
        actions.dtype == F32 and actions.ndim == 2 and actions.shape[0] == T > 0 < actions.shape[1]
    ):
        action_dim = actions.shape[1]
    else:
        return False
    parts = (actions, obs, last_obs, logp, rewards, *flags)
    out.steps, out.obs_dim, out.action_dim, out.logp_dim = (
        T,
        obs.shape[1],
        action_dim,
        logp.shape[1],
    )
    out.data = b"".join(np.ascontiguousarray(a) for a in parts)
    return True


def unpack_columns(c: pb.Columns, agent: str = "trajectory") -> tuple[dict, np.ndarray]:
    """The eight columns of a ``Columns`` buffer, views of its bytes, and the view of all
    its float values (one array, for a finiteness check); ``WireError`` if the sizes are
    negative, the bytes are not exactly what they say, or a bool byte is not 0 or 1."""
    T, D, A, K = c.steps, c.obs_dim, c.action_dim, c.logp_dim
    if min(T, D, A, K) < 0:
        raise WireError("bad_shape", f"{agent}.columns: negative size in {(T, D, A, K)}")
    columns, values = column_views(c.data, T, D, A, K, 1, f"{agent}.columns")
    columns[C.LAST_OBS] = columns[C.LAST_OBS][0]
    return columns, values


def column_views(
    data: bytes, rows: int, D: int, A: int, K: int, episodes: int, where: str
) -> tuple[dict, np.ndarray]:
    """The eight columns laid out as ``Columns.data`` over ``rows`` steps and ``episodes``
    rows of ``last_obs`` ([episodes, D]), views of ``data``, and the view of every float
    value; ``WireError`` if the bytes are not exactly what the sizes (none negative) say,
    or a bool byte is not 0 or 1. ``where`` names the buffer in the errors."""
    S = rows
    n = S * A + S * D + episodes * D + S * K + S  # float32 values
    start = 0 if A else 8 * S  # Discrete: int64 actions first
    end = start + 4 * n
    if end + 3 * S != len(data):
        raise WireError(
            "bad_size",
            f"{where}: {len(data)} bytes do not hold {S} steps of obs {D}, actions {A}, "
            f"logp {K} ({end + 3 * S} would)",
        )
    if data[end:].translate(None, b"\x00\x01"):
        raise WireError("bad_bool", f"{where}: bool bytes must be 0 or 1")
    f = np.frombuffer(data, F32, n, start)
    flags = np.frombuffer(data, BOOL, 3 * S, end)
    i = S * A
    try:  # numpy refuses a shape whose size overflows, even one with no element (S = 0)
        actions = f[:i].reshape(S, A) if A else np.frombuffer(data, I64, S)
        obs = f[i : i + S * D].reshape(S, D)
        i += S * D
        last_obs = f[i : i + episodes * D].reshape(episodes, D)
        i += episodes * D
        logp = f[i : i + S * K].reshape(S, K)
    except ValueError as err:
        raise WireError("bad_shape", f"{where}: sizes {(S, D, A, K)}: {err}") from err
    i += S * K
    columns = {
        C.OBS: obs,
        C.ACTIONS: actions,
        C.LOGP: logp,
        C.REWARDS: f[i:],
        C.TERMINATED: flags[:S],
        C.TRUNCATED: flags[S : 2 * S],
        C.SUCCESS: flags[2 * S :],
        C.LAST_OBS: last_obs,
    }
    return columns, f


def parse_episode(data: bytes) -> pb.Episode:
    """The ``Episode`` message of serialised bytes; ``WireError("undecodable")`` if they
    are not one (random or truncated bytes)."""
    try:
        return pb.Episode.FromString(data)
    except DecodeError as err:
        raise WireError("undecodable", f"not an Episode message: {err}") from err


def parse_batch(data: bytes) -> pb.EpisodeBatch:
    """The ``EpisodeBatch`` message of serialised bytes (its episodes still bytes, parsed
    one by one with ``parse_episode``); ``WireError("undecodable")`` if they are not one."""
    try:
        return pb.EpisodeBatch.FromString(data)
    except DecodeError as err:
        raise WireError("undecodable", f"not an EpisodeBatch message: {err}") from err


def encode_batch(episodes: list[bytes]) -> bytes:
    """The serialised ``EpisodeBatch`` of serialised episodes (``Episode`` bytes)."""
    return pb.EpisodeBatch(episodes=episodes).SerializeToString()


def float_columns(traj: AgentTrajectory) -> list[np.ndarray]:
    """The columns of ``traj`` that must hold finite values: ``FLOAT_COLUMNS`` that are
    float (Discrete actions are int64)."""
    return [a for a in map(traj.column, FLOAT_COLUMNS) if a.dtype.kind == "f"]


def decode_episode(msg: pb.Episode, floats: list[np.ndarray] | None = None) -> Episode:
    """The episode of ``msg``, its arrays views of the message's bytes. ``floats``: a list
    that gets every float value of the episode, in as few arrays as the wire allows (one
    per packed trajectory), for a finiteness check over a batch."""
    trajectories: dict[str, AgentTrajectory] = {}
    outcome: dict[str, str] = {}
    for m in msg.trajectories:
        agent = m.agent
        if agent in trajectories:
            raise WireError("duplicate_agent", f"agent {agent!r} appears twice in the episode")
        if m.HasField("columns"):
            if any(map(m.HasField, C.ALL_COLUMNS)):
                raise WireError(
                    "mixed_columns", f"{agent}: columns come packed and as tensors; send one"
                )
            columns, values = unpack_columns(m.columns, agent)
            traj = AgentTrajectory(agent, m.policy_id, m.version, **columns)
            if floats is not None:
                floats.append(values)
        else:
            traj = AgentTrajectory(  # the columns spelt out: the door's hot path
                agent,
                m.policy_id,
                m.version,
                obs=from_tensor(m.obs, f"{agent}.{C.OBS}"),
                actions=from_tensor(m.actions, f"{agent}.{C.ACTIONS}"),
                logp=from_tensor(m.logp, f"{agent}.{C.LOGP}"),
                rewards=from_tensor(m.rewards, f"{agent}.{C.REWARDS}"),
                terminated=from_tensor(m.terminated, f"{agent}.{C.TERMINATED}"),
                truncated=from_tensor(m.truncated, f"{agent}.{C.TRUNCATED}"),
                success=from_tensor(m.success, f"{agent}.{C.SUCCESS}"),
                last_obs=from_tensor(m.last_obs, f"{agent}.{C.LAST_OBS}"),
            )
            if floats is not None:
                floats.extend(float_columns(traj))
        trajectories[agent] = traj
        outcome[agent] = m.outcome
    return Episode(msg.scene_id, msg.worker_id, trajectories, outcome)


# -- weights ------------------------------------------------------------------
def encode_weights(
    version: int,
    weights: dict[str, ActorWeights],
    done: bool = False,
    plan: list[dict[str, str]] | None = None,
) -> pb.Weights:
    """The weights broadcast: every actor (league snapshots under their player ids) and
    the league's seats of the next episodes (``plan``)."""
    msg = pb.Weights(version=version, done=done)
    for pid, w in weights.items():
        a = msg.actors.add(policy_id=pid, head=w.head)
        for name, array in w.arrays.items():
            to_tensor(array, a.arrays[name])
    for seats in plan or ():
        msg.plan.add().seats.update(seats)
    return msg


def decode_weights(msg: pb.Weights) -> tuple[int, dict[str, ActorWeights], bool]:
    weights = {
        a.policy_id: ActorWeights(
            a.head, {name: from_tensor(t, f"{a.policy_id}.{name}") for name, t in a.arrays.items()}
        )
        for a in msg.actors
    }
    return msg.version, weights, msg.done


def decode_plan(msg: pb.Weights) -> list[dict[str, str]]:
    """The league's seats of the next episodes, as ``encode_weights`` wrote them."""
    return [dict(s.seats) for s in msg.plan]
