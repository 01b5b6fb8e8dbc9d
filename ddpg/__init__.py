"""DDPG and DQN of the thesis, in JAX with Haiku and optax.

Modules: `config` (Table 4.1 as frozen dataclasses), `networks` (Figure 4.2), `noise`
(Ornstein-Uhlenbeck), `replay`, `losses`, `ddpg_agent` (Algorithm 2), `dqn_agent`
(Algorithm 1), `fast_loop` (MJX, one compiled scan per chunk), `parallel` (the seeds
over devices and cores), `jax_setup` (devices and compilation cache), `host_loop`
(dm_control), `train` (one entry point), `outputs` and `manifest` (results on disk).

Experiments: `registry` (experiments.yaml resolved), `runner` (runs one, in trial
groups), `checkpoint` (resumable runs), `store` (results, checksummed and merged),
`experiments` (the door the book uses), `jobs` (submitit), `analysis` and
`analysis_run` (the task's own objective), `cli` (``python -m ddpg``).
"""
from ddpg import jax_setup

# One JAX device per CPU core and a persistent compilation cache (see `ddpg.jax_setup`);
# a no-op once JAX has started.
jax_setup.configure()

from ddpg.agents.config import DDPGConfig, DQNConfig  # noqa: E402

__all__ = ["DDPGConfig", "DQNConfig"]
