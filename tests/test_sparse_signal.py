"""The critic's TD error beside the sparse reward's action cost: which updates count, which
trials, and the sentence the sparse section pastes."""
import numpy as np
import pytest

from ddpg import sparse_signal
from ddpg.experiments import load_registry
from ddpg.store import ExperimentResult

STEPS = 100


def _hanging(action: float) -> np.ndarray:
    """A test episode (steps, [a, s0, s1/pi]) at a constant action with the pole down."""
    return np.stack([np.full(STEPS, action), np.zeros(STEPS), np.ones(STEPS)], axis=-1)


def _result(losses, actions, name="sparse_k4_warmup10k") -> ExperimentResult:
    """A result of `name` (smoke profile) with per-chunk TD losses (trials, 4 chunks) and
    one final test episode per trial at the given constant action."""
    experiment = load_registry().resolve(name, "smoke")
    steps = np.linspace(0, experiment.run.total_steps, 5).astype(int)
    trajectories = np.stack([np.stack([_hanging(0.0), _hanging(a)]) for a in actions])
    metrics = {"eval_steps": steps, "test_returns": np.zeros((len(actions), 5, 1)),
               "test_trajectories": trajectories, "trajectory_steps": steps[[0, -1]],
               "metric_critic_loss": np.asarray(losses, np.float32)}
    return ExperimentResult(experiment, metrics, {}, None)


def test_the_rms_td_error_averages_the_updates_of_the_later_chunks_only():
    nan = np.nan
    result = _result([[nan, 0.01, 0.04, 0.07],    # the warm-up chunk holds no update
                      [9.0, nan, 0.09, 0.09],     # early chunks do not count
                      [nan, nan, nan, nan]], [1.0, 0.0, 1.0])
    # Chunks end at 1/4, 1/2, 3/4 and all of the budget: from half on, the last three.
    np.testing.assert_allclose(sparse_signal.td_error_rms(result)[:2], [0.2, 0.3], rtol=1e-5)
    assert np.isnan(sparse_signal.td_error_rms(result)[2])
    np.testing.assert_allclose(sparse_signal.td_error_rms(result, since=1.0)[:2],
                               [np.sqrt(0.07), 0.3], rtol=1e-5)


def test_the_action_cost_is_the_sparse_rewards_own_and_other_inputs_are_refused():
    result = _result([[0.01] * 4], [1.0])
    assert sparse_signal.action_cost(result) == 0.03
    with pytest.raises(ValueError, match="action_cost: baseline has reward 'swingup'; "
                                         "allowed: 'sparse'"):
        sparse_signal.action_cost(_result([[0.01] * 4], [1.0], name="baseline"))
    del result.metrics["metric_critic_loss"]
    with pytest.raises(ValueError, match="stores no 'metric_critic_loss'"):
        sparse_signal.td_error_rms(result)


def test_the_sentence_sets_all_and_pinned_trials_errors_beside_the_cost():
    k4 = _result([[np.nan, 0.0036] * 2, [np.nan, 0.0064] * 2, [np.nan, 0.0016] * 2],
                 [1.0, -1.0, 0.2])  # two pinned, one way or the other; one not
    k1 = _result([[np.nan, 0.0009] * 2], [0.5], name="sparse_k1_warmup10k")
    text = sparse_signal.signal_sentence({"k4": k4, "k1": k1})
    assert text.startswith("Off the band this reward pays only the action cost: for an actor "
                           "pinned at full force that never reaches the band, full force and "
                           "rest differ in value by c = 0.03 at every state")
    assert (" median: k4, 0.060 over its 3 trials (2.0 times c) and 0.070 over the 2 pinned; "
            "k1, 0.030 over its 1 trial (1.0 times c). Where that error") in text
    unmeasured = _result([[np.nan] * 4], [1.0])
    assert sparse_signal.signal_sentence({"k4": unmeasured}).endswith(
        "No trial of these settings has a TD error measured after 50% of its budget, so "
        "there is nothing to set beside it.")
