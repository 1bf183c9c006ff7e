"""2v2 soccer (SPEC section 3): ``SoccerEnv`` and its scripted reference players."""

import os

# MuJoCo picks its OpenGL backend when it is first imported: default to headless EGL.
os.environ.setdefault("MUJOCO_GL", "egl")

from envs.soccer.config import SoccerConfig  # noqa: E402
from envs.soccer.env import AGENTS, SoccerEnv, agent_kind, agent_team  # noqa: E402
from envs.soccer.scripted import make_scripted  # noqa: E402

__all__ = ["AGENTS", "SoccerConfig", "SoccerEnv", "agent_kind", "agent_team", "make_scripted"]
