"""DDPG and DQN of the thesis, in JAX with Haiku and optax.

Modules: `config` (Table 4.1 as frozen dataclasses), `networks` (Figure 4.2), `noise`
(Ornstein-Uhlenbeck), `replay`, `losses`, `ddpg_agent` (Algorithm 2), `dqn_agent`
(Algorithm 1), `fast_loop` (MJX, scanned and vmapped), `host_loop` (dm_control),
`train` (one entry point), `outputs` and `manifest` (results on disk), `cli`.
"""
from ddpg.config import DDPGConfig, DQNConfig

__all__ = ["DDPGConfig", "DQNConfig"]
