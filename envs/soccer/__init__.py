"""2v2 soccer (SPEC section 3): ``SoccerEnv`` and its scripted reference players."""

from envs.soccer.config import SoccerConfig
from envs.soccer.env import AGENTS, SoccerEnv, agent_kind, agent_team
from envs.soccer.scripted import make_scripted

__all__ = ["AGENTS", "SoccerConfig", "SoccerEnv", "agent_kind", "agent_team", "make_scripted"]
