"""The USV duel: an attacker boat tries to reach a guarded target, a defender boat intercepts.

``USVDuelEnv(**config)`` is the PettingZoo ``ParallelEnv`` (config: ``USVConfig``);
``make_scripted(agent, **kwargs)`` the scripted reference player for ``attacker`` or
``defender``; ``VERSION`` the env's version (1; what changed: ``USVDuelEnv``'s docstring).
"""

from envs.usv.config import RewardScales, USVConfig
from envs.usv.env import VERSION, USVDuelEnv
from envs.usv.scripted import make_scripted

__all__ = ["VERSION", "RewardScales", "USVConfig", "USVDuelEnv", "make_scripted"]
