"""Adversarial MuJoCo scenes as PettingZoo ``ParallelEnv``s.

``envs.make(name, **config)`` builds a scene by name:

- ``"usv"``: the unmanned-surface-vessel duel (``envs/usv``), agents
  ``attacker`` and ``defender``;
- ``"soccer"``: 2v2 soccer (``envs/soccer``), agents ``blue_goalie``,
  ``blue_striker``, ``red_goalie``, ``red_striker``;
- ``"gym:<id>"``: any gymnasium environment, as a one-agent scene whose agent
  is ``agent`` of kind ``agent`` (to check the PPO core on standard tasks);
- ``"<module>:<callable>"``: your own PettingZoo ``ParallelEnv`` factory, e.g.
  ``"my_pkg.scenes:HarbourEnv"``, imported by every process that hosts a scene.

Every env returned here offers, besides the PettingZoo API:

- ``env.agent_kind(agent) -> str``: the agent's kind; agents of one kind share
  spaces and reward meaning, so the learner maps them to kind-specific
  networks without knowing the env;
- ``env.agent_team(agent) -> str``: the agent's team ("" when the env has none);
- ``infos[agent]["success"]`` (bool) and ``infos[agent]["outcome"]`` (str) at
  the agent's last step, and ``infos[agent]["reward_terms"]`` at every step.

``envs.scripted(name, agent, **kwargs)`` returns the scripted reference player
for that agent of that env: a callable ``policy(obs) -> action`` that sees the
same observation a learned agent gets, with ``policy.reset(seed)``.
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import Any

ENV_NAMES = ("usv", "soccer")

# name -> (module, env class, scripted factory)
_REGISTRY = {
    "usv": ("envs.usv", "USVDuelEnv", "make_scripted"),
    "soccer": ("envs.soccer", "SoccerEnv", "make_scripted"),
}


def _entry(name: str) -> tuple[Any, str, str]:
    if name not in _REGISTRY:
        known = ", ".join([*ENV_NAMES, "gym:<id>", "<module>:<callable>"])
        raise ValueError(f"env: unknown env {name!r}; known: {known}")
    module_name, cls_name, scripted_name = _REGISTRY[name]
    return importlib.import_module(module_name), cls_name, scripted_name


def _factory(name: str):
    """The callable behind a ``"<module>:<callable>"`` env name."""
    module_name, _, attr = name.partition(":")
    if os.getcwd() not in sys.path:  # console scripts do not put the working dir on the path
        sys.path.append(os.getcwd())
    try:
        return getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"env: cannot import env factory {name!r}: {err}") from None


def make(name: str, **config: Any):
    """Build the scene ``name`` with ``config`` (keyword overrides of its config)."""
    if not isinstance(name, str):
        raise ValueError(f"env: the env name must be a string, got {type(name).__name__}")
    if name.startswith("gym:"):
        from envs.gym_scene import GymScene

        return GymScene(name[len("gym:") :], **config)
    if ":" in name:
        return _factory(name)(**config)
    module, cls_name, _ = _entry(name)
    return getattr(module, cls_name)(**config)


def scripted(name: str, agent: str, **kwargs: Any):
    """The scripted reference player for ``agent`` of env ``name``."""
    module, _, scripted_name = _entry(name)
    return getattr(module, scripted_name)(agent, **kwargs)


def validate_name(name: str) -> None:
    """Raise ``ValueError`` if ``name`` is not an env ``make`` can build."""
    if isinstance(name, str) and name.startswith("gym:"):
        from envs.gym_scene import check_id

        check_id(name[len("gym:") :])
        return
    if isinstance(name, str) and ":" in name:
        _factory(name)
        return
    if not isinstance(name, str) or name not in _REGISTRY:
        known = ", ".join([*ENV_NAMES, "gym:<id>", "<module>:<callable>"])
        raise ValueError(f"env: unknown env {name!r}; known: {known}")
