"""Stored policies scored on dm_control's own ``cartpole.swingup`` task.

Whatever reward and control step an experiment trained with, its final policies can be
run, unchanged, on the benchmark task that published results use: dm_control's suite
environment itself (its start, its reward, its 1000 steps of 0.01 s), so that a number
here is comparable with a number in a paper. The policy sees the observation it was
trained on, built from the suite's physics, and acts at its own control step (holding
each action for that many of the suite's steps).
"""
from __future__ import annotations

import numpy as np
from dm_control import suite

from ddpg.experiments.loading import load_policies
from ddpg.experiments.registry import Registry
from ddpg.training.run_config import fresh_start_seed
from tasks.cartpole import observe, physics_steps_per_control

SUITE_CONTROL_TIMESTEP = 0.01  # cartpole.swingup acts every physics step


def swingup_returns(policy, episodes: int, seed: int) -> np.ndarray:
    """Returns of `policy` (a ddpg.experiments.loading.Policy) over `episodes` episodes of
    dm_control's cartpole.swingup, the suite's own starts drawn from `seed`."""
    task = policy.experiment.task
    hold = physics_steps_per_control(task.control_timestep) // physics_steps_per_control(
        SUITE_CONTROL_TIMESTEP)
    env = suite.load("cartpole", "swingup", task_kwargs={"random": seed})
    returns = []
    for _ in range(episodes):
        timestep, total, step = env.reset(), 0.0, 0
        while not timestep.last():
            if step % hold == 0:
                data = env.physics.data
                action = np.clip(policy(observe(task.observation, data.qpos.copy(),
                                                data.qvel.copy())), -1.0, 1.0)
            timestep = env.step(action)
            total += timestep.reward
            step += 1
        returns.append(total)
    return np.asarray(returns, np.float32)


def swingup_scores(name: str, profile: str, episodes: int = 10,
                   registry: Registry | None = None) -> dict[int, np.ndarray]:
    """Trial -> its final policy's returns on dm_control's cartpole.swingup (`episodes`
    each; trial t's starts from `fresh_start_seed(t)`, apart from every training seed)."""
    return {t: swingup_returns(policy, episodes, fresh_start_seed(t))
            for t, policy in load_policies(name, profile, registry=registry).items()}
