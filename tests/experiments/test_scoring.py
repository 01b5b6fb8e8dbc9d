"""Policies scored on dm_control's own cartpole.swingup: the suite's task, the policy's
own observation and control step."""
import numpy as np
import pytest
from dm_control import suite

from conftest import tiny_yaml
from ddpg.experiments import loading, runner, scoring, store
from ddpg.experiments.loading import load_policy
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


NATIVE_YAML = tiny_yaml(seeds=2, steps=300, eval_every=100, hidden=8, batch_size=8,
                        replay_capacity=500, warmup_steps=50, episode_length=50)


def test_a_native_score_experiment_stores_its_policies_scores_in_place_of_its_networks(
        tiny_registry, tmp_path, monkeypatch):
    declared = NATIVE_YAML.replace("    budget: 300\n", "    budget: 300\n    native_score: true\n")
    lean = tiny_registry(declared).resolve("tiny", "smoke")
    assert lean.native_score and not lean.keep_networks
    plain_registry = tiny_registry(NATIVE_YAML)
    plain = plain_registry.resolve("tiny", "smoke")
    assert plain.keep_networks and not plain.native_score
    # Storage only: the config hash is that of the same experiment without the field.
    assert lean.config_hash == plain.config_hash
    # The plain experiment keeps its networks and is scored from its stored policies.
    plain_store = tmp_path / "plain"
    monkeypatch.setenv("DDPG_RESULTS", str(plain_store))
    runner.run_experiment(plain, show_progress=False)
    from_policies = loading.swingup_scores("tiny", "smoke", registry=plain_registry)
    assert sorted(from_policies) == [0, 1]
    # The native_score experiment scores the same policies as each group is stored.
    registry = tiny_registry(declared)
    first = runner.run_experiment(lean, trials=(1,), show_progress=False)
    assert not first.has_networks and not (first.folder / "final_params.npz").exists()
    assert first.metrics[scoring.METRIC].shape == (1, scoring.EPISODES)
    merged = runner.run_experiment(lean, show_progress=False)  # and groups merge
    assert merged.trials == (0, 1)
    with monkeypatch.context() as patch:
        patch.setattr(loading, "trial_scores", None)  # read from the metrics, not scored again
        stored = loading.swingup_scores("tiny", "smoke", registry=registry)
    for trial in (0, 1):
        np.testing.assert_array_equal(stored[trial], from_policies[trial])
        assert stored[trial].shape == (scoring.EPISODES,) and np.all(stored[trial] >= 0)
    with pytest.raises(ValueError, match="keeps no network parameters \\(the experiment declares "
                                         "native_score: its policies' scores are in its metrics"):
        load_policy("tiny", "smoke", 0, registry=registry)
    with pytest.raises(ValueError, match="episodes: 'tiny' \\(smoke\\) stored its scores over 10"):
        loading.swingup_scores("tiny", "smoke", episodes=3, registry=registry)
    # A group without the scores or the networks to compute them does not merge into it.
    without = {k: v[:1] for k, v in merged.metrics.items() if k != scoring.METRIC
               and k not in store.SHARED_METRICS}
    without.update({k: merged.metrics[k] for k in store.SHARED_METRICS if k in merged.metrics})
    with pytest.raises(ValueError, match="a group to merge holds no swingup_returns and no "
                                         "networks to compute them from"):
        store.merge(lean, [((5,), without, {}, [])], scoring.with_native_scores)
    # A result stored with its networks becomes a native_score one when written again: the
    # same scores, computed from its networks, which are then dropped.
    monkeypatch.setenv("DDPG_RESULTS", str(plain_store))
    with pytest.raises(ValueError, match="declares native_score; merging its groups takes score="):
        store.rewrite(lean)
    rewritten = store.rewrite(lean, score=scoring.with_native_scores)
    assert not rewritten.has_networks and not (rewritten.folder / "final_params.npz").exists()
    np.testing.assert_array_equal(rewritten.metrics[scoring.METRIC],
                                  np.stack([from_policies[0], from_policies[1]]))
    with pytest.raises(ValueError, match="experiment 'tiny': native_score: must be true or false, "
                                         "got 'yes'"):
        tiny_registry(NATIVE_YAML.replace("    budget: 300\n", "    budget: 300\n    native_score: 'yes'\n"))
