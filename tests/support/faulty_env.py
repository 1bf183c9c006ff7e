"""The toy walk scene, broken in chosen scene workers: ``BrokenWalkEnv(broken={"scene-1":
"exit"})`` builds a ``WalkEnv`` everywhere except in the Ray actor named ``scene-1``, whose
process dies at once (``"exit"``, as a native crash in a model loader would end it) or
whose env constructor raises (``"raise"``, as a bad env config would). The learner and
the driver, which build the env to read its spaces, are never broken."""

from __future__ import annotations

import os

from tests.support.toy_env import WalkEnv

EXIT_CODE = 3


def BrokenWalkEnv(broken: dict | None = None, **config) -> WalkEnv:
    import ray

    name = ray.get_runtime_context().get_actor_name() if ray.is_initialized() else None
    how = (broken or {}).get(name or "")
    if how == "exit":
        os._exit(EXIT_CODE)
    if how == "raise":
        raise ValueError(f"broken env in {name}")
    return WalkEnv(**config)
