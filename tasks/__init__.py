"""The cart-pole swing-up of the thesis, on dm_control and as its MJX twin.

`tasks` knows nothing of the agents: it offers a task configuration, the reward
functions, the observation functions, a dm_control environment and a pure-JAX
environment that share all of them.
"""
from tasks import headless  # noqa: F401  (before anything imports mujoco)
from tasks.config import TaskConfig
from tasks.rewards import REWARDS, make_reward

__all__ = ["TaskConfig", "REWARDS", "make_reward"]
