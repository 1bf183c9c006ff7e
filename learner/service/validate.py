"""The door: every episode is checked against the policies' spaces before it
can touch the buffer. A rejected episode changes nothing; its ``reason`` is
counted and sent back as the gRPC status detail."""

from __future__ import annotations

import numpy as np

from learner.contract import columns as C
from learner.contract.blocks import Block
from learner.contract.episode import Episode
from learner.contract.mapping import PolicyMapping, PolicySpec
from learner.contract.stats import SCRIPTED
from learner.contract.wire import FLOAT_COLUMNS, WireError, float_columns

MAX_EPISODE_STEPS = 100_000
DTYPE = {name: np.dtype(name) for name in ("float32", "int64", "bool")}


class Rejected(WireError):
    """An episode that does not fit the run."""


def validate_episode(
    ep: Episode,
    specs: dict[str, PolicySpec],
    mapping: PolicyMapping,
    current_version: int,
    max_steps: int = MAX_EPISODE_STEPS,
    allow_scripted: bool = False,
    allow_snapshots: bool = False,
    values_checked: bool = False,
) -> None:
    """Raise ``Rejected(reason, message)`` unless ``ep`` fits the run exactly. With
    ``allow_scripted``, an agent may be recorded as played by its scripted player; with
    ``allow_snapshots`` (the league), by a frozen snapshot of its own policy
    (``"<pid>@v<n>"``); at least one agent must be its newest policy. ``values_checked``:
    the caller found every float column finite already (``finite``, over a batch)."""
    if ep.scene_id < 0:
        raise Rejected("bad_scene", f"scene_id {ep.scene_id} is negative")
    agents = set(ep.trajectories)
    known = set(mapping.agents)
    if agents - known:
        raise Rejected("unknown_agent", f"unknown agents {sorted(agents - known)}")
    if known - agents:
        raise Rejected("missing_agent", f"episode lacks agents {sorted(known - agents)}")
    scripted = 0
    for agent, traj in ep.trajectories.items():
        expected = mapping.policy_for(agent, ep.scene_id)
        if allow_scripted and traj.policy_id == SCRIPTED:
            scripted += 1
            if scripted == len(ep.trajectories):
                raise Rejected("no_learner", "no agent of the episode plays its newest policy")
            _check_columns(agent, traj, specs[expected], max_steps, values_checked)
            continue
        if allow_snapshots and traj.policy_id.startswith(f"{expected}@v"):
            if not traj.policy_id[len(expected) + 2 :].isdigit():
                raise Rejected("unknown_policy", f"{agent}: bad snapshot id {traj.policy_id!r}")
            scripted += 1
            if scripted == len(ep.trajectories):
                raise Rejected("no_learner", "no agent of the episode plays its newest policy")
            _check_columns(agent, traj, specs[expected], max_steps, values_checked)
            continue
        spec = specs.get(traj.policy_id)
        if spec is None:
            raise Rejected("unknown_policy", f"{agent}: unknown policy {traj.policy_id!r}")
        if expected != traj.policy_id:
            raise Rejected(
                "wrong_policy",
                f"{agent}: policy {traj.policy_id!r} does not play this agent in scene "
                f"{ep.scene_id}",
            )
        if traj.version > current_version:
            raise Rejected(
                "future_version",
                f"{agent}: version {traj.version} is newer than the learner's {current_version}",
            )
        if traj.version < 0:
            raise Rejected("bad_version", f"{agent}: version {traj.version} is negative")
        _check_columns(agent, traj, spec, max_steps, values_checked)


def _expect(agent: str, name: str, a: np.ndarray, shape: tuple, dtype: str) -> None:
    if a.dtype != DTYPE[dtype]:  # the dtype objects: their names are slow to read
        raise Rejected("bad_dtype", f"{agent}.{name}: dtype {a.dtype.name}, expected {dtype}")
    if a.shape != shape:
        raise Rejected("bad_shape", f"{agent}.{name}: shape {a.shape}, expected {shape}")


def all_finite(episodes: list[Episode]) -> bool:
    """Whether every float column of every episode holds only finite values: one pass
    over them all, for a batch (``validate_episode`` checks one episode's columns one by
    one, and says which is not finite)."""
    return finite(
        [a for ep in episodes for t in ep.trajectories.values() for a in float_columns(t)]
    )


def finite(arrays: list[np.ndarray]) -> bool:
    """Whether every value of every array is finite (the float values of a batch, as
    ``wire.decode_episode`` collects them)."""
    return not arrays or bool(np.isfinite(np.concatenate(arrays, axis=None)).all())


def _check_columns(
    agent: str, traj, spec: PolicySpec, max_steps: int, values_checked: bool = False
) -> None:
    T = int(traj.rewards.shape[0]) if traj.rewards.ndim == 1 else -1
    if T <= 0:
        raise Rejected("empty", f"{agent}: rewards must be a non-empty [T] array")
    if T > max_steps:
        raise Rejected("too_long", f"{agent}: {T} steps exceed the limit of {max_steps}")
    _expect(agent, C.REWARDS, traj.rewards, (T,), "float32")
    _expect(agent, C.OBS, traj.obs, (T, spec.obs_dim), "float32")
    _expect(agent, C.LAST_OBS, traj.last_obs, (spec.obs_dim,), "float32")
    _expect(agent, C.LOGP, traj.logp, (T, spec.logp_dim), "float32")
    for name in (C.TERMINATED, C.TRUNCATED, C.SUCCESS):
        _expect(agent, name, traj.column(name), (T,), "bool")
    if spec.discrete:
        _expect(agent, C.ACTIONS, traj.actions, (T,), "int64")
        if traj.actions.min() < 0 or traj.actions.max() >= spec.act_dim:
            raise Rejected("bad_action", f"{agent}.actions: outside 0..{spec.act_dim - 1}")
    else:
        _expect(agent, C.ACTIONS, traj.actions, (T, spec.act_dim), "float32")
    for name in () if values_checked else FLOAT_COLUMNS:
        a = traj.column(name)
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise Rejected("not_finite", f"{agent}.{name}: holds NaN or infinite values")
    ended = traj.terminated | traj.truncated
    if not ended[-1] or np.count_nonzero(ended) != 1:  # ends at its last step, only there
        raise Rejected(
            "bad_episode_end", f"{agent}: must end (terminated or truncated) at its last step only"
        )


def block_fits(
    block: Block,
    specs: dict[str, PolicySpec],
    mapping: PolicyMapping,
    current_version: int,
    max_steps: int = MAX_EPISODE_STEPS,
    allow_scripted: bool = False,
    allow_snapshots: bool = False,
) -> bool:
    """Whether every episode of ``block`` fits the run, as ``validate_episode`` would find
    each, but with one pass over each column of the whole block. ``False`` says only that
    one does not: ``validate_episode`` of each in turn then says which, and why."""
    n = len(block.scene_ids)
    if n == 0:
        return True
    known = mapping.agents
    if len(block.agents) != len(known) or {a.agent for a in block.agents} != set(known):
        return False
    if min(block.scene_ids) < 0:
        return False
    frozen = [0] * n  # agents played by a scripted player or a snapshot, per episode
    for a in block.agents:
        expected = {s: mapping.policy_for(a.agent, s) for s in set(block.scene_ids)}
        wanted = set()
        for i, (pid, version) in enumerate(zip(a.policy_ids, a.versions, strict=True)):
            base = expected[block.scene_ids[i]]
            wanted.add(base)
            if pid == base:
                if not 0 <= version <= current_version:
                    return False
            elif (allow_scripted and pid == SCRIPTED) or (
                allow_snapshots and pid.startswith(f"{base}@v") and pid[len(base) + 2 :].isdigit()
            ):
                frozen[i] += 1
            else:
                return False
        if any(base not in specs or not _columns_fit(a, specs[base], max_steps) for base in wanted):
            return False
    return max(frozen) < len(block.agents)


def _columns_fit(a, spec: PolicySpec, max_steps: int) -> bool:
    """The block's columns of one agent against its policy's spec: the layout fixes their
    dtypes and shapes from the sizes, so the sizes, the values and the episode ends."""
    c = a.columns
    if c[C.OBS].shape[1] != spec.obs_dim or c[C.LOGP].shape[1] != spec.logp_dim:
        return False
    steps = a.steps
    if steps.min() <= 0 or steps.max() > max_steps:
        return False
    actions = c[C.ACTIONS]
    if spec.discrete:
        if a.action_dim != 0 or actions.min() < 0 or actions.max() >= spec.act_dim:
            return False
    elif a.action_dim != spec.act_dim:
        return False
    if not np.isfinite(a.values).all():
        return False
    ended = c[C.TERMINATED] | c[C.TRUNCATED]  # each trajectory ends at its last step only
    last = np.asarray(a.starts[1:]) - 1
    return bool(ended[last].all()) and int(np.count_nonzero(ended)) == len(last)
