"""One entry point for a training run: build the agent, pick the backend, show progress."""
from __future__ import annotations

import time

import jax
from tqdm.auto import tqdm

from ddpg.agents.agent import Agent
from ddpg.agents.config import DDPGConfig, DQNConfig
from ddpg.agents.ddpg import make_ddpg
from ddpg.agents.dqn import make_dqn
from ddpg.agents.shared_phi import make_shared_phi_ddpg
from ddpg.training.result import TrainResult
from ddpg.training.run_config import RunConfig
from tasks.config import TaskConfig


def make_agent(config: DDPGConfig | DQNConfig, task: TaskConfig) -> Agent:
    if isinstance(config, DDPGConfig):
        if config.shared_phi:
            return make_shared_phi_ddpg(config, task.observation_size)
        return make_ddpg(config, task.observation_size)
    if isinstance(config, DQNConfig):
        return make_dqn(config, task.observation_size)
    raise TypeError(f"config: expected DDPGConfig or DQNConfig, got {type(config).__name__}")


def train(config: DDPGConfig | DQNConfig, task: TaskConfig, run: RunConfig,
          show_progress: bool = True) -> TrainResult:
    """Train one trial per seed of `run` and return the evaluations; writes nothing."""
    run.validate(task.episode_length)
    agent = make_agent(config, task)
    total = run.total_steps * (len(run.seeds) if run.backend == "dm_control" else 1)
    unit = "step" if run.backend == "dm_control" or len(run.seeds) == 1 else f"step x{len(run.seeds)}"
    with tqdm(total=total, unit=unit, disable=not show_progress, smoothing=0.3,
              desc=f"{type(config).__name__[:-6]} on {run.backend}") as bar:
        if run.backend == "mjx":
            from ddpg.training.mjx_loop import train_mjx
            from tasks.cartpole_mjx import CartPoleMJX

            return train_mjx(agent, CartPoleMJX(task), run, progress=bar.update)
        from ddpg.training.dm_control_loop import train_dm_control

        return train_dm_control(agent, task, run, progress=bar.update)


def timed_train(*args, **kwargs):
    start = time.time()
    result = train(*args, **kwargs)
    return result, time.time() - start


def free_compiled_programs() -> None:
    """Drop every compiled program this process holds (JAX's caches of traced and
    compiled functions) and collect them, so that their machine code is unmapped. The
    persistent compilation cache on disk is kept: the next run of a shape reloads it."""
    import gc

    jax.clear_caches()
    gc.collect()
