"""Episode blocks: several episodes of one worker in one ``EpisodeBlock``, column by column.

A block holds, per agent, the columns of all its episodes' trajectories in one buffer
(``AgentBlock.data``, laid out as ``Columns.data`` over every row), so that the learner
reads a block with a handful of ``np.frombuffer`` views and checks it with one pass per
column (``learner.service.validate.block_fits``), where an ``EpisodeBatch`` costs a parse,
a decode and a check per episode. ``decode_block`` checks what ``decode_episode`` checks
(sizes, bool bytes, one trajectory per agent) and returns the episodes as views of the
message's bytes, each exactly the ``Episode`` that ``PushEpisodes`` would have taken.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import accumulate

import numpy as np
from google.protobuf.message import DecodeError

from learner.contract import columns as C
from learner.contract.episode import AgentTrajectory, Episode
from learner.contract.wire import BOOL, F32, I64, WireError, column_views
from protos import mpo_pb2 as pb


@dataclass
class AgentColumns:
    """One agent's trajectories in a block: the per-episode fields, and each column over
    all the block's rows (``last_obs``: one row an episode); episode i's rows start at
    ``starts[i]``."""

    agent: str
    policy_ids: list[str]
    versions: list[int]
    steps: np.ndarray  # [N] int64
    starts: list[int]  # [N + 1]
    action_dim: int
    columns: dict[str, np.ndarray]
    values: np.ndarray  # every float value of the columns, for one finiteness check
    row_bytes: int  # bytes a step, and ``4 * obs_dim`` an episode besides


@dataclass
class Block:
    """An ``EpisodeBlock`` decoded: its episodes (``items``: episode, incarnation, index,
    as ``ingest_batch`` takes them), each one's size on the wire, and its columns."""

    worker_id: str
    incarnation: str
    scene_ids: list[int]
    indices: list[int]
    agents: list[AgentColumns]
    items: list[tuple[Episode, str, int]] = field(default_factory=list)
    sizes: list[int] = field(default_factory=list)  # bytes of each episode's columns


def parse_block(data: bytes) -> pb.EpisodeBlock:
    """The ``EpisodeBlock`` of serialised bytes; ``WireError("undecodable")`` if they are
    not one."""
    try:
        return pb.EpisodeBlock.FromString(data)
    except DecodeError as err:
        raise WireError("undecodable", f"not an EpisodeBlock message: {err}") from err


def decode_block(msg: pb.EpisodeBlock) -> Block:
    """The episodes of ``msg``, their arrays views of its bytes. ``WireError`` if a
    per-episode field has another length than the block's episodes (``bad_block``), an
    agent appears twice, a size is negative, a buffer is not exactly what its sizes say
    or a bool byte is not 0 or 1: then none of the block is taken."""
    n = len(msg.scene_id)
    if len(msg.episode_index) != n:
        raise WireError("bad_block", f"{n} scene ids but {len(msg.episode_index)} episode indices")
    agents: list[AgentColumns] = []
    outcomes: list[list[str]] = []
    for m in msg.agents:
        if any(a.agent == m.agent for a in agents):
            raise WireError("duplicate_agent", f"agent {m.agent!r} appears twice in the block")
        agents.append(_agent_columns(m, n))
        outcomes.append(list(m.outcome))
    block = Block(
        msg.worker_id, msg.incarnation, list(msg.scene_id), list(msg.episode_index), agents
    )
    sizes = np.zeros(n, np.int64)
    for a in agents:
        sizes += a.steps * a.row_bytes + 4 * a.columns[C.LAST_OBS].shape[1]
    block.sizes = sizes.tolist()
    names = [(a, a.columns, a.starts) for a in agents]
    for i, scene_id in enumerate(block.scene_ids):
        trajectories = {}
        for a, c, starts in names:
            s, e = starts[i], starts[i + 1]
            trajectories[a.agent] = AgentTrajectory(
                a.agent,
                a.policy_ids[i],
                a.versions[i],
                c[C.OBS][s:e],
                c[C.ACTIONS][s:e],
                c[C.LOGP][s:e],
                c[C.REWARDS][s:e],
                c[C.TERMINATED][s:e],
                c[C.TRUNCATED][s:e],
                c[C.SUCCESS][s:e],
                c[C.LAST_OBS][i],
            )
        outcome = {a.agent: o[i] for a, o in zip(agents, outcomes, strict=True)}
        episode = Episode(scene_id, msg.worker_id, trajectories, outcome)
        block.items.append((episode, msg.incarnation, block.indices[i]))
    return block


def _agent_columns(m: pb.AgentBlock, n: int) -> AgentColumns:
    agent = m.agent
    lengths = (len(m.policy_id), len(m.version), len(m.outcome), len(m.steps))
    if lengths != (n,) * 4:
        raise WireError(
            "bad_block",
            f"{agent}: policy_id, version, outcome and steps hold {lengths} values, "
            f"not one for each of the block's {n} episodes",
        )
    D, A, K = m.obs_dim, m.action_dim, m.logp_dim
    steps = list(m.steps)
    if min(D, A, K, *steps, 0) < 0:
        raise WireError("bad_shape", f"{agent}: negative size in the block's sizes")
    columns, values = column_views(m.data, sum(steps), D, A, K, n, agent)
    return AgentColumns(
        agent,
        list(m.policy_id),
        list(m.version),
        np.asarray(steps, np.int64),
        [0, *accumulate(steps)],
        A,
        columns,
        values,
        (8 if A == 0 else 4 * A) + 4 * D + 4 * K + 4 + 3,
    )


def encode_block(
    episodes: list[Episode], incarnation: str = "", first_index: int = 0
) -> pb.EpisodeBlock:
    """The ``EpisodeBlock`` of ``episodes``, numbered ``first_index`` onwards. They must be
    one worker's, with the same agents in the same order, each agent's columns of one
    layout (``wire.pack_columns``'): ``ValueError`` otherwise (send them as ``Episode``
    messages instead)."""
    msg = pb.EpisodeBlock(incarnation=incarnation)
    if not episodes:
        return msg
    first = episodes[0]
    agents = list(first.trajectories)
    msg.worker_id = first.worker_id
    for ep in episodes:
        if ep.worker_id != first.worker_id or list(ep.trajectories) != agents:
            raise ValueError("encode_block: episodes of one worker with the same agents only")
    msg.scene_id.extend(ep.scene_id for ep in episodes)
    msg.episode_index.extend(range(first_index, first_index + len(episodes)))
    for agent in agents:
        ts = [ep.trajectories[agent] for ep in episodes]
        m = msg.agents.add(agent=agent)
        m.policy_id.extend(t.policy_id for t in ts)
        m.version.extend(t.version for t in ts)
        m.outcome.extend(ep.outcome.get(agent, "") for ep in episodes)
        m.steps.extend(len(t) for t in ts)
        m.data = _pack(agent, ts, m)
    return msg


def _pack(agent: str, ts: list[AgentTrajectory], m: pb.AgentBlock) -> bytes:
    t0 = ts[0]
    D, K = t0.obs.shape[1], t0.logp.shape[1]
    discrete = t0.actions.ndim == 1
    A = 0 if discrete else t0.actions.shape[1]
    for t in ts:
        T = len(t)
        ok = (
            t.obs.dtype == F32
            and t.obs.shape == (T, D)
            and t.last_obs.dtype == F32
            and t.last_obs.shape == (D,)
            and t.logp.dtype == F32
            and t.logp.shape == (T, K)
            and t.rewards.dtype == F32
            and t.rewards.shape == (T,)
            and all(f.dtype == BOOL and f.shape == (T,) for f in _flags(t))
            and (
                (t.actions.dtype == I64 and t.actions.shape == (T,))
                if discrete
                else (t.actions.dtype == F32 and t.actions.shape == (T, A) and A > 0)
            )
        )
        if not ok:
            raise ValueError(f"encode_block: {agent}'s columns differ in layout between episodes")
    m.obs_dim, m.action_dim, m.logp_dim = D, A, K
    parts = [
        *(t.actions for t in ts),
        *(t.obs for t in ts),
        *(t.last_obs for t in ts),
        *(t.logp for t in ts),
        *(t.rewards for t in ts),
        *(t.terminated for t in ts),
        *(t.truncated for t in ts),
        *(t.success for t in ts),
    ]
    return b"".join(np.ascontiguousarray(a) for a in parts)


def _flags(t: AgentTrajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return t.terminated, t.truncated, t.success
