"""The boats' actions: checked at the door (``ValueError`` naming the agent and the
problem, before the env is touched) and mapped to a throttle over the whole action range."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def throttle(a0: float, min_throttle: float) -> float:
    """Throttle in [min_throttle, 1] (a fraction of the max thrust) for the action a0.

    The whole action range maps linearly: a0 = -1 gives ``min_throttle``, a0 = +1 full
    thrust, strictly increasing in between (when min_throttle < 1); a0 outside [-1, 1] is
    clipped first.
    """
    return min_throttle + (1.0 - min_throttle) * (min(max(a0, -1.0), 1.0) + 1.0) * 0.5


def check_keys(actions: dict[str, Any], agents: tuple[str, ...]) -> None:
    """``ValueError`` for an action of an unknown agent, then for a missing one."""
    for agent in actions:
        if agent not in agents:
            raise ValueError(f"usv: action for unknown agent {agent!r}; agents are {list(agents)}")
    for agent in agents:
        if agent not in actions:
            raise ValueError(f"usv: no action for agent {agent!r}")


def checked_action(actions: dict[str, Any], agent: str) -> tuple[float, float]:
    """The agent's action as two finite floats, or ``ValueError`` naming agent and problem."""
    a = actions[agent]
    if type(a) is np.ndarray and a.shape == (2,) and a.dtype.kind == "f":
        a0, a1 = a.tolist()
    else:
        try:
            arr = np.asarray(a, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(f"usv: action for agent {agent!r} is not numeric: {err}") from None
        if arr.shape != (2,):
            raise ValueError(
                f"usv: action for agent {agent!r} has shape {arr.shape}, expected (2,)"
            )
        a0, a1 = arr.tolist()
    if not (math.isfinite(a0) and math.isfinite(a1)):
        raise ValueError(f"usv: action for agent {agent!r} is not finite (NaN or inf): {[a0, a1]}")
    return a0, a1
