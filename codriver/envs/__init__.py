"""codriver.envs: the batched vehicle environment (``make_env``) and its parts.

Importing this package registers the Gymnasium ids "codriver/Race-v0" and "codriver/TOR-v0".
"""

from codriver.envs import gym as _gym
from codriver.envs.config import ACTION_LAYOUTS, RaceConfig, TorConfig
from codriver.envs.env import DrivingEnv
from codriver.envs.factory import make_env
from codriver.envs.scenarios import OUTCOMES, REACTION_METHODS

_gym.register()

__all__ = ["ACTION_LAYOUTS", "DrivingEnv", "OUTCOMES", "REACTION_METHODS", "RaceConfig", "TorConfig",
           "make_env"]
