"""The literal setting's finding: reward terms of an episode, and its sentences, on the
real dm_control task and on hand-built results."""
import numpy as np
import pytest

from ddpg.book import literal_setting as book_literal
from ddpg.experiments import analyses as analysis
from ddpg.experiments.registry import load_registry
from ddpg.experiments.store import ExperimentResult

STEPS = 100


def _literal(finals, angles):
    """A hand-built baseline_literal result (full profile): three evaluations, the last
    with these final returns and these constant pole angles (over pi)."""
    experiment = load_registry().resolve("baseline_literal", "full")
    trials = len(finals)
    trajectories = np.zeros((trials, 3, STEPS, 3), np.float32)
    trajectories[:, :, :, 2] = 0.99
    trajectories[:, -1, :, 2] = np.asarray(angles)[:, None]
    returns = np.full((trials, 3, 2), -500.0)
    returns[:, -1] = np.asarray(finals)[:, None]
    metrics = {"eval_steps": np.arange(3) * 500_000, "test_returns": returns,
               "test_trajectories": trajectories}
    return ExperimentResult(experiment, metrics, {}, None)


def test_hanging_still_pays_only_the_pole_term_and_a_sparse_task_is_refused():
    task = load_registry().resolve("baseline_literal", "full").task
    terms = book_literal.hanging_terms(task)
    assert terms == pytest.approx({"pole": -0.5 * task.episode_length, "action": 0.0,
                                   "position": 0.0, "spin": 0.0, "shift": 0.0})
    sparse = load_registry().resolve("sparse_k4_warmup10k", "full").task
    with pytest.raises(ValueError, match="reward: .* 'sparse'; allowed: 'handcrafted'"):
        book_literal.hanging_terms(sparse)


def test_a_breakdown_splits_the_episodes_return_into_its_terms():
    """A policy at rest on the real task: the terms add up to the episode's return, and a
    pole left hanging neither turns nor comes up."""
    experiment = load_registry().resolve("baseline_literal", "full")
    found = book_literal.breakdown(_AtRest(experiment, trial=3), seed=7)
    assert found.trial == 3 and found.turns == 0 and not found.swings_up
    assert 0.0 <= found.highest < 18.0  # it stays near the bottom
    assert sum(found.terms.values()) == pytest.approx(found.episode_return, abs=1e-6)
    assert found.terms["action"] == 0.0 and found.terms["shift"] == 0.0
    # Hanging from dm_control's start (a small random offset): about hanging still.
    assert found.terms["pole"] == pytest.approx(-0.5 * experiment.task.episode_length, rel=0.02)


class _AtRest:
    """A policy that never pushes, with what a breakdown reads of a trained one."""

    def __init__(self, experiment, trial):
        self.experiment, self.trial = experiment, trial

    def __call__(self, obs):
        return np.zeros(1)


def _breakdown(trial, pole, spin, turns=0, up=False, highest=45.0):
    terms = {"pole": pole, "action": -20.0, "position": -25.0, "spin": spin, "shift": 0.0}
    return book_literal.Breakdown(trial, terms, sum(terms.values()), turns, up, highest)


def test_the_breakdown_sentence_ranks_the_costs_and_says_what_every_trial_does():
    task = load_registry().resolve("baseline_literal", "full").task
    swinging = {0: _breakdown(0, -450.0, -600.0), 1: _breakdown(1, -440.0, -500.0, highest=50.0)}
    text = book_literal.breakdown_sentence(swinging, task)
    # Against hanging still's -500 pole term: gains 50 and 60, median 55.
    assert "the pole term gains them 55" in text
    assert "the costs are 550 for the spin term, 25 for the position term, 20 for the action term" in text
    assert ("None of their poles goes over the top in the episode, and they rise at most 48 "
            "degrees from hanging (median; 45 to 50)") in text
    assert "without bringing it over the top" in text
    # One trial that turns, or comes up, or never leaves the bottom, or gains more height
    # than it pays in spin: the closing sentence is not said.
    for odd in (_breakdown(1, -440.0, -500.0, turns=2), _breakdown(1, -440.0, -500.0, up=True),
                _breakdown(1, -440.0, -500.0, highest=10.0), _breakdown(1, -100.0, -300.0)):
        assert "without bringing it" not in book_literal.breakdown_sentence({0: swinging[0], 1: odd}, task)
    turning = book_literal.breakdown_sentence({0: swinging[0], 1: _breakdown(1, -440.0, -500.0,
                                                                             turns=2)}, task)
    assert "Their poles go over the top 1 time in the episode (median; 0 to 2)" in turning
    assert book_literal.breakdown_sentence({}, task) == ""


def test_the_outcome_counts_trials_below_hanging_still_and_says_when_it_is_partial():
    result = _literal([-1200.0, -400.0], [0.99, 0.0])
    text = book_literal.outcome_sentence(result, -500.0)
    assert text.startswith("At the last evaluation 1 of the 2 trials run so far (of 10) swing "
                           "the pole up and 1 hold it")
    assert "median final test return is -800, and 1 of 2 score below hanging still." in text
    assert "below hanging" not in book_literal.outcome_sentence(result, None)


def _objective(up_test, hanging_test, up_learned, hanging_learned):
    spec = analysis.resolve("x", {"kind": "reward_objective", "control_timesteps": [0.01],
                                  "episode_seconds": 10, "discounts": [0.99, 1.0],
                                  "rewards": [{"reward": "handcrafted"}]}, "test")
    returns = np.zeros((1, 1, 2, 2))
    returns[0, 0, 0, 0], returns[0, 0, 1, 0] = up_learned, up_test
    returns[..., 1] = -1e9
    hanging = np.array([[[hanging_learned, hanging_test]]])
    return {"analysis": spec, "returns": returns, "hanging_still": hanging}


def test_the_objective_sentence_says_whether_discounting_reverses_the_order():
    result = _literal([-1000.0], [0.99])
    reversed_ = book_literal.objective_sentence(result, _objective(13.0, -500.0, -86.0, -50.0))
    assert ("hanging still scores -500 and the best swing-up that the optimiser found scores 13; "
            "discounted at the critic's 0.99, the order is reversed: hanging still -50.0 against "
            "-86.0.") in reversed_
    same = book_literal.objective_sentence(result, _objective(13.0, -500.0, -40.0, -50.0))
    assert "the order is the same" in same
    assert book_literal.objective_sentence(result, None) == ""
    parts = book_literal.literal_parts(result, _objective(13.0, -500.0, -86.0, -50.0), {})
    assert "1 of 1 score below hanging still" in parts["outcome"]


def test_the_critic_sentence_says_the_search_fails_only_where_the_critic_is_right():
    from ddpg.book.pilots import replay_value_of_constant_reward

    result = _literal([-1000.0, -1000.0], [0.99, 0.99])
    objective = _objective(13.0, -500.0, -86.0, -50.0)
    assert book_literal.critic_sentence(result, objective) == ""  # no critic metrics stored
    own = replay_value_of_constant_reward(-1.0, 1000, 0.99, result.experiment.agent.time_limit)
    hanging = replay_value_of_constant_reward(-0.5, 1000, 0.99, result.experiment.agent.time_limit)
    assert own < hanging

    def with_critic(estimate):
        metrics = dict(result.metrics, metric_q_mean=np.array([[np.nan, estimate]] * 2),
                       train_returns=np.array([[-900.0, -527.0], [-800.0, np.nan]]))
        return ExperimentResult(result.experiment, metrics, {}, None)

    right = book_literal.critic_sentence(with_critic(own * 1.05), objective)
    assert f"minibatches is {own * 1.05:.1f}" in right
    assert (f"median final test return it would estimate {own:.1f}, and at hanging still's "
            f"{hanging:.1f}") in right
    assert "2 x 2 training episodes, noise on, scores -527, against 13 for the swing-up" in right
    assert "what fails is the search for a better policy" in right
    wrong = book_literal.critic_sentence(with_critic(own * 1.5), objective)
    assert wrong and "what fails" not in wrong
    assert book_literal.critic_sentence(with_critic(own), None) == ""
