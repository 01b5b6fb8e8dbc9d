"""Final policies, rebuilt from stored networks, and scored on dm_control's own
``cartpole.swingup`` task.

Both the store's reader (`ddpg.experiments.loading.load_policies`) and the store itself,
as it merges a group of a native_score experiment (`with_native_scores`), build policies here
(`policies_from`), the same way, so that a score computed at either point is the same
number.

Whatever reward and control step an experiment trained with, its final policies can be
run, unchanged, on the benchmark task that published results use: dm_control's suite
environment itself (its start, its reward, its 1000 steps of 0.01 s), so that a number
here is comparable with a number in a paper. The policy sees the observation it was
trained on, built from the suite's physics, and acts at its own control step (holding
each action for that many of the suite's steps).

An experiment declared with ``native_score: true`` keeps no networks: each group's
policies are scored here when the store merges it (`with_native_scores`), and the scores
are stored in its metrics under `METRIC`. `ddpg.experiments.loading.swingup_scores` reads
them there, or scores the stored policies of any other experiment, by the same protocol.
"""
from __future__ import annotations

import jax
import numpy as np
from dm_control import suite

from ddpg.experiments.registry import Experiment
from ddpg.training.dm_control_loop import evaluate_dm, greedy_action
from ddpg.training.outputs import restore_params
from ddpg.training.run_config import fresh_start_seed
from ddpg.training.train import make_agent
from tasks.cartpole import observe, physics_steps_per_control
from tasks.config import TaskConfig

SUITE_CONTROL_TIMESTEP = 0.01  # cartpole.swingup acts every physics step
EPISODES = 10  # per trial: the protocol of every stored score
METRIC = "swingup_returns"  # (trials, EPISODES), in the metrics of a native_score experiment


class Policy:
    """A trained trial's deterministic policy: `policy(obs) -> action` in [-1, 1]."""

    def __init__(self, experiment: Experiment, trial: int, agent, state, act=None):
        self.experiment, self.trial, self.agent, self.state = experiment, trial, agent, state
        self._act = act or greedy_action(agent)  # policies of one experiment share it
        # What the policy reads of the state (`Agent.acting`): the same actions, at a
        # fraction of the per-call cost of passing the whole state, once per step.
        self._acting = agent.acting(state)

    def __call__(self, obs):
        return np.asarray(self._act(self._acting, np.asarray(obs, np.float32)))

    def evaluate(self, episodes: int = 2, seed: int = 0, task: TaskConfig | None = None):
        """Returns and the first trajectory (a, s0, s1/pi) on the dm_control task."""
        return evaluate_dm(self.agent, self._acting, task or self.experiment.task, episodes,
                           seed, greedy=self._act)


def policies_from(experiment: Experiment, params: dict[str, np.ndarray],
                  held: tuple[int, ...], trials: tuple[int, ...]) -> dict[int, Policy]:
    """Trial -> final policy, for `trials`, from `params` (name -> arrays whose leading
    axis runs over the trials `held`, as `ddpg.training.outputs.flatten_params` names
    them); the policies share one agent and one compiled action."""
    agent = make_agent(experiment.agent, experiment.task)
    template = agent.init(jax.random.PRNGKey(0))
    act = greedy_action(agent)
    return {t: Policy(experiment, t, agent, restore_params(template, params, held.index(t)), act)
            for t in trials}


def swingup_returns(policy, episodes: int, seed: int) -> np.ndarray:
    """Returns of `policy` (a `Policy`) over `episodes` episodes of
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


def with_native_scores(experiment: Experiment, part):
    """A part of a native_score experiment's result, (trials, metrics, params, groups) as
    `ddpg.experiments.store.merge` merges it, with its scores in its metrics: computed from
    its networks (`score_networks`) where they are not there yet."""
    trials, metrics, params, groups = part
    if METRIC in metrics:
        return part
    if not params:
        raise ValueError(f"{experiment.name} [{experiment.profile}]: a group to merge holds no "
                         f"{METRIC} and no networks to compute them from (the experiment "
                         "declares native_score); rerun that group")
    return trials, {**metrics, METRIC: score_networks(experiment, params, tuple(trials))}, params, groups
