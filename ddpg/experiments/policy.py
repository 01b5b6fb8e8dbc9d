"""A trained trial's final policy, rebuilt from stored network parameters.

Both the store's reader (`ddpg.experiments.loading.load_policies`) and the end of a run
(`ddpg.experiments.scoring`, which scores the policies before their networks may be
dropped) build policies here, the same way, so that a score computed at either point is
the same number.
"""
from __future__ import annotations

import jax
import numpy as np

from ddpg.experiments.registry import Experiment
from ddpg.training.dm_control_loop import evaluate_dm, greedy_action
from ddpg.training.outputs import restore_params
from ddpg.training.train import make_agent
from tasks.config import TaskConfig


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
