"""The exploration_reach analysis: the warm-up replayed exactly as training ran it (its
returns equal the stored train returns to the bit), the band counted as the reward
counts it, and the spec's faults named."""
import numpy as np
import pytest

from conftest import tiny_yaml
from ddpg.experiments import analysis_run, runner
from ddpg.experiments.loading import load_analysis

# A sparse reward with a wide band, so that a few hundred steps of exploration find it.
# A warm-up of two chunks (eval_every), replayed chunk by chunk as training ran it.
SPARSE = tiny_yaml(seeds=2, steps=600, eval_every=200, hidden=8, batch_size=4,
                   replay_capacity=800, warmup_steps=400, episode_length=20).replace(
    "    task: {episode_length: 20}",
    "    task: {episode_length: 20, reward: sparse, reward_params: {magnitude: 4.0, threshold: 3.0}}")
ANALYSIS = """analyses:
  reach:
    kind: exploration_reach
    experiment: tiny
    trials: [0, 1]
    episodes: 10
    explorations:
      sb3_noise: {noise_dt: 0.01}
      uniform: {warmup_policy: uniform}
"""


def test_the_warmup_is_replayed_as_training_ran_it_and_its_band_counted(tiny_registry):
    registry = tiny_registry(SPARSE.replace("profiles:\n  smoke:", "profiles:\n  full:")
                             + ANALYSIS)
    experiment = registry.resolve("tiny", "full")
    trained = runner.run_experiment(experiment, show_progress=False)
    analysis = registry.resolve_analysis("reach")
    assert analysis.names == ("own", "sb3_noise", "uniform")
    analysis_run.run(analysis, show_progress=False)
    found = load_analysis("reach", registry)
    warmup_episodes = experiment.agent.warmup_steps // experiment.task.episode_length
    # The replayed warm-up is the stored one: the same returns, to the bit.
    stored = trained.metrics["train_returns"][:, :warmup_episodes]
    assert found["own_returns"].shape == (2, warmup_episodes)
    np.testing.assert_array_equal(found["own_returns"], stored)
    # A step is rewarded exactly where the pole is in the band: k = 4 each such step, less
    # an action cost of at most 0.03 per step.
    band, returns = found["own_band_steps"], found["own_returns"]
    assert band.sum() > 0
    assert np.all(returns <= 4.0 * band + 1e-4)
    assert np.all(returns >= 4.0 * band - 0.03 * 20 - 1e-4)
    assert np.all((found["own_least_angle"] < 3.0) == (band > 0))
    np.testing.assert_allclose(found["own_best_cos"], np.cos(found["own_least_angle"]), atol=1e-6)
    for name in ("sb3_noise", "uniform"):
        assert found[f"{name}_band_steps"].shape == (2, 10)
    # Uniform actions are another exploration: not the noise's episodes again.
    assert not np.array_equal(found["uniform_returns"], found["own_returns"][:, :10])


@pytest.mark.parametrize("change, message", [
    ({"experiment: tiny": "experiment: nope"}, "experiment: unknown 'nope'"),
    ({"trials: [0, 1]": "trials: [0, 7]"}, "trials: must be a list of distinct trials"),
    ({"episodes: 10": "episodes: 0"}, "episodes: must be a whole number >= 1"),
    ({"episodes: 10": "episodes: 5"}, "not whole chunks of the experiment's 200"),
    ({"episodes: 10": "episodes: 50"}, "overflow the replay memory"),
    ({"noise_dt: 0.01": "noise_dtt: 0.01"}, "unknown agent field 'noise_dtt'"),
    ({"reward: sparse, reward_params: {magnitude: 4.0, threshold: 3.0}": "reward: swingup"},
     "must train on the sparse reward"),
])
def test_a_faulty_spec_is_refused_naming_the_field(tiny_registry, change, message):
    text = SPARSE.replace("profiles:\n  smoke:", "profiles:\n  full:") + ANALYSIS
    for old, new in change.items():
        assert old in text
        text = text.replace(old, new)
    with pytest.raises(ValueError, match=message):
        tiny_registry(text).resolve_analysis("reach")
