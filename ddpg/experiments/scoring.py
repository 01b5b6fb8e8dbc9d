"""Final policies scored on dm_control's own ``cartpole.swingup`` task.

Whatever reward and control step an experiment trained with, its final policies can be
run, unchanged, on the benchmark task that published results use: dm_control's suite
environment itself (its start, its reward, its 1000 steps of 0.01 s), so that a number
here is comparable with a number in a paper. The policy sees the observation it was
trained on, built from the suite's physics, and acts at its own control step (holding
each action for that many of the suite's steps).

An experiment declared with ``native_score: true`` keeps no networks: each group's
policies are scored here when the store merges it (`score_networks`), and the scores
are stored in its metrics under `METRIC`. `swingup_scores` reads them there, or scores the stored
policies of any other experiment, by the same protocol.
"""
from __future__ import annotations

import numpy as np
from dm_control import suite

from ddpg.experiments import store
from ddpg.experiments.policy import Policy, policies_from
from ddpg.experiments.registry import Experiment, Registry, load_registry
from ddpg.training.run_config import fresh_start_seed
from tasks.cartpole import observe, physics_steps_per_control

SUITE_CONTROL_TIMESTEP = 0.01  # cartpole.swingup acts every physics step
EPISODES = 10  # per trial: the protocol of every stored score
METRIC = store.NATIVE_SCORES  # (trials, EPISODES), in the metrics of a native_score experiment


def swingup_returns(policy, episodes: int, seed: int) -> np.ndarray:
    """Returns of `policy` (a ddpg.experiments.policy.Policy) over `episodes` episodes of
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


def trial_scores(policies: dict[int, Policy], episodes: int = EPISODES) -> np.ndarray:
    """(trials, episodes): each trial's returns on cartpole.swingup, in the dict's order,
    trial t's starts from `fresh_start_seed(t)`, apart from every training seed."""
    return np.stack([swingup_returns(policy, episodes, fresh_start_seed(t))
                     for t, policy in policies.items()])


def score_networks(experiment: Experiment, params: dict[str, np.ndarray],
                   trials: tuple[int, ...]) -> np.ndarray:
    """(trials, EPISODES): the scores of the final networks `params` (name -> arrays over
    `trials`), as the store asks for a native_score experiment (`store.merge`)."""
    return trial_scores(policies_from(experiment, params, trials, trials))


def swingup_scores(name: str, profile: str, episodes: int = EPISODES,
                   registry: Registry | None = None) -> dict[int, np.ndarray]:
    """Trial -> its final policy's returns on dm_control's cartpole.swingup (`episodes`
    each): read from the metrics where the run stored them, else scored here."""
    from ddpg.experiments import loading  # the door to the runner, which imports this module

    registry = registry or load_registry()
    stored = loading.load_stored(name, profile, registry)
    if stored is not None and METRIC in stored.metrics:
        if episodes != EPISODES:
            raise ValueError(f"episodes: {name!r} ({profile}) stored its scores over "
                             f"{EPISODES} episodes per trial, not {episodes!r}")
        return dict(zip(stored.trials, np.asarray(stored.metrics[METRIC])))
    policies = loading.load_policies(name, profile, registry=registry)
    return dict(zip(sorted(policies), trial_scores(policies, episodes)))
