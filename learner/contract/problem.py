"""What the learner needs to know of an env (agents, policies, spaces), and the scripted
opponent pool of a run: built from a ``TrainConfig`` alike by the drivers, the learner
service, the evaluation and the scene workers."""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import envs
from learner.contract.config import ConfigError, TrainConfig
from learner.contract.mapping import PolicyMapping, PolicySpec, agent_team


@dataclass
class Problem:
    """What the learner needs to know of the env: agents, policies, spaces."""

    mapping: PolicyMapping
    specs: dict[str, PolicySpec]
    agents: list[str]


def build_problem(cfg: TrainConfig) -> Problem:
    env = envs.make(cfg.env, **cfg.env_config)
    try:
        mode = cfg.policy_mapping
        if mode == "auto":
            has_team = any(agent_team(env, a) for a in env.possible_agents)
            mode = "team_kind" if has_team else "kind"
        mapping = PolicyMapping(env, mode, cfg.population)
        agents = list(env.possible_agents)
        _check_scripted_agents(cfg, agents)
        return Problem(mapping, mapping.specs(env), agents)
    finally:
        env.close()


def _check_scripted_agents(cfg: TrainConfig, agents: list[str]) -> None:
    """``scripted_opponents`` given per agent names agents of the env."""
    if not isinstance(cfg.scripted_opponents, dict):
        return
    unknown = sorted(set(cfg.scripted_opponents) - set(agents))
    if unknown:
        raise ConfigError(
            f"scripted_opponents: no agent {', '.join(map(repr, unknown))} in env "
            f"{cfg.env!r}; its agents: {', '.join(agents)}"
        )


def has_scripted(env_name: str, agents: list[str]) -> bool:
    """Whether the env has a scripted player for each of ``agents``."""
    if ":" in env_name:  # gym:<id> and user factories have no scripted players
        return False
    try:
        for agent in agents:
            envs.scripted(env_name, agent)
    except (ValueError, KeyError, NotImplementedError):
        return False
    return True


def scripted_factory(cfg: TrainConfig) -> Callable[[str], Callable] | None:
    """``agent -> the env's scripted player``, or None for an env without them."""
    env = envs.make(cfg.env, **cfg.env_config)
    try:
        agents = list(env.possible_agents)
    finally:
        env.close()
    return functools.partial(envs.scripted, cfg.env) if has_scripted(cfg.env, agents) else None


def opponent_pool(cfg: TrainConfig) -> dict[str, Any]:
    """SceneRunner's keyword arguments for the scripted-opponent pool of ``cfg``."""
    if cfg.scripted_share() <= 0:
        return {}
    return {
        "scripted_opponents": cfg.scripted_opponents,
        "scripted_factory": functools.partial(envs.scripted, cfg.env),
    }
