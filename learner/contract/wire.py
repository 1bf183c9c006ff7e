"""Episodes and weights to and from the protobuf messages of ``protos/mpo.proto``.

Arrays travel as raw little-endian bytes with dtype and shape. Decoding checks
that the bytes parse as the message, that they fit the declared dtype and shape (a
truncated or padded array is refused) and that a bool array holds only 0 and 1;
whether an episode fits a policy is ``learner.service.validate``'s job.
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
MAX_DIMS = 4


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
def encode_episode(ep: Episode, incarnation: str = "", episode_index: int = 0) -> pb.Episode:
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
        for name in C.ALL_COLUMNS:
            to_tensor(traj.column(name), getattr(m, name))
    return msg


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


def decode_episode(msg: pb.Episode) -> Episode:
    trajectories: dict[str, AgentTrajectory] = {}
    outcome: dict[str, str] = {}
    for m in msg.trajectories:
        agent = m.agent
        if agent in trajectories:
            raise WireError("duplicate_agent", f"agent {agent!r} appears twice in the episode")
        trajectories[agent] = AgentTrajectory(  # the columns spelt out: the door's hot path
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
