"""Policies scored on dm_control's own cartpole.swingup: the suite's task, the policy's
own observation and control step."""
import numpy as np
from dm_control import suite

from ddpg.experiments import scoring
from ddpg.experiments.registry import load_registry
from tasks.cartpole import thesis_state


class RecordingPolicy:
    """Stands in for a stored policy: pushes right for 0.5 s, then nothing, and records
    what it was shown."""

    def __init__(self, experiment):
        self.experiment, self.seen = experiment, []

    def __call__(self, obs):
        self.seen.append(np.asarray(obs))
        return np.array([1.0 if len(self.seen) <= 10 else 0.0], np.float32)


def test_a_policy_acts_at_its_own_step_on_the_suites_task_and_sees_its_own_observation():
    experiment = load_registry().resolve("pilot_thesis_reward_0.05s", "pilot")  # 0.05 s, 4-d state
    policy = RecordingPolicy(experiment)
    [score] = scoring.swingup_returns(policy, episodes=1, seed=3)
    assert len(policy.seen) == 200  # 1000 suite steps of 0.01 s, one decision per 0.05 s
    assert policy.seen[0].shape == (4,)
    # The same episode run by hand on the suite: the same start, each action held 5 steps.
    env = suite.load("cartpole", "swingup", task_kwargs={"random": 3})
    timestep = env.reset()
    np.testing.assert_allclose(policy.seen[0], thesis_state(env.physics.data.qpos,
                                                            env.physics.data.qvel), rtol=1e-6)
    total = 0.0
    for step in range(1000):
        timestep = env.step(np.array([1.0 if step < 50 else 0.0]))
        total += timestep.reward
    assert timestep.last()
    assert score == np.float32(total)
    assert 0.0 < score < 1000.0  # the suite's reward: at most 1 per step
