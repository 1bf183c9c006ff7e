"""The USV duel: an attacker boat tries to reach a guarded target, a defender boat intercepts.

``USVDuelEnv(**config)`` is the PettingZoo ``ParallelEnv`` (config: ``USVConfig``);
``make_scripted(agent, **kwargs)`` the scripted reference player for ``attacker`` or
``defender``.
"""

from envs.usv.config import RewardScales, USVConfig
from envs.usv.env import USVDuelEnv
from envs.usv.scripted import make_scripted

__all__ = ["RewardScales", "USVConfig", "USVDuelEnv", "make_scripted"]
