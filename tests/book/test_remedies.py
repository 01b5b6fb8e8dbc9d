"""A remedy over a whole run, compared trial by trial with the thesis's agent (ddpg.book.forensics.remedies),
on hand-built results."""
import numpy as np
import pytest

from ddpg.book import measures
from ddpg.book.forensics import remedies
from ddpg.book.results import Shown
from ddpg.experiments import manifest
from ddpg.experiments.registry import load_registry
from ddpg.experiments.store import ExperimentResult

STEPS = 100  # per stored test episode


def _episode(action, upright_steps=0):
    """A stored test episode: constant action; the pole hanging (s1/pi = 0.99) but for its
    last `upright_steps`, where it is exactly upright."""
    t = np.zeros((STEPS, 3), np.float32)
    t[:, 0] = action
    t[:, 2] = 0.99
    if upright_steps:
        t[-upright_steps:, 2] = 0.0
    return t


AMD, INTEL = {"cpu": "AMD EPYC"}, {"cpu": "Intel(R) Xeon(R) Processor"}


def _shown(name, trials, returns, episodes, profile="full", device=AMD):
    """A stored result of `name` with the given trials, their mean test returns per
    evaluation (at 0, 1/4, 1/2, 3/4 and all of the budget) and last test episodes, all
    run in one group on `device`."""
    experiment = load_registry().resolve(name, profile)
    steps = np.linspace(0, experiment.run.total_steps, 5).astype(int)
    returns = np.asarray(returns, np.float32)[:, :, None].repeat(2, axis=2)
    trajectories = np.stack([np.stack([_episode(0.0)] * 4 + [e]) for e in episodes])
    metrics = {"eval_steps": steps, "test_returns": returns, "test_trajectories": trajectories,
               "trajectory_steps": steps}
    return Shown(ExperimentResult(experiment, metrics, {"trials": list(trials),
                                  "groups": [{"trials": list(trials), "device": device}]}, None),
                 profile, "full")


def _thesis():
    """Four trials, every one pinned at the rail and scoring the same -30 throughout."""
    return _shown("sparse_k4_warmup10k", [0, 1, 2, 3], [[-30.0] * 5] * 4,
                  [_episode(1.0)] * 4)


def _freed():
    """Three of the four trials: one that holds the goal through the later half, one that
    found it once and fell back, and one at rest."""
    return _shown("sparse_k4_warmup10k_freed", [0, 1, 2],
                  [[0, -1, 5, 6, 7], [0, 3, -1, 0, 0], [0, 0, 0, 0, 0]],
                  [_episode(0.2, upright_steps=30), _episode(0.0), _episode(0.0)])


def test_the_facts_of_the_trials_both_store():
    before, after = _thesis(), _freed()
    trials = remedies.shared_trials(before, after)
    assert trials == (0, 1, 2)
    np.testing.assert_allclose(remedies.later_half_above_rest(after.result), [1, 0, 0])
    mask = np.array([[True, False, True], [True, True, True], [False, True, True]])
    assert measures.run_start(mask, [0, 10, 20]).tolist() == [20, 0, 10]
    with pytest.raises(ValueError, match="mask: every row must end in True"):
        measures.run_start(mask[:, :2], [0, 10])
    assert remedies.trial_facts(after.result, trials) == {
        "pinned": 0, "since": [500_000], "above": 1, "ever": 2, "holds": 1, "swung": 1,
        "balanced": 1, "band": 0.0, "return": 0.0, "still": 1}
    assert remedies.trial_facts(before.result, trials) == {
        "pinned": 3, "since": [], "above": 0, "ever": 0, "holds": 0, "swung": 0, "balanced": 0,
        "band": 0.0, "return": -30.0, "still": 3}


def test_the_sentence_says_what_the_change_alone_did():
    text = remedies.whole_run_sentence(_thesis(), _freed(), "both remedies")
    assert text.startswith("The 3 trials both store ran 1,000,000 steps from the same seeds on "
                           "one processor model. They are 3 of 10 so far: the count is "
                           "provisional.")
    assert text.endswith("With both remedies, 1 of the 3 ends above an actor at rest's return "
                         "at the last evaluation, against 0 without. 1 stays above it through "
                         "the later half, against 0. From the same seeds, the change alone "
                         "makes that difference in these trials.")
    rows = remedies.whole_run_rows(_thesis(), _freed(), ("thesis", "remedied"))
    assert [r["agent"] for r in rows] == ["thesis", "remedied"]
    assert rows[1]["pinned at a rail"] == "0/3" and rows[0]["pinned at a rail"] == "3/3"
    assert rows[1]["above 0 at the end"] == "1/3" and rows[1]["above 0 at some test"] == "2/3"
    assert rows[1]["above it through the later half"] == "1/3"
    assert rows[0]["last test return (median)"] == "-30.0"
    assert rows[0]["unchanged over the later half"] == "3/3"
    # The same comparison the other way round: the change keeps fewer at the goal.
    assert remedies.whole_run_sentence(_freed(), _thesis(), "no remedy").endswith(
        "With no remedy, none of the 3 finds the goal in 1,000,000 steps: all 3 end pinned at "
        "a rail.")
    # Off the rail and still short of the goal: the sentence says which, from the counts.
    at_rest = _shown("sparse_k4_warmup10k_freed", [0, 1, 2], [[0.0] * 5] * 3, [_episode(0.0)] * 3)
    assert remedies.whole_run_sentence(_thesis(), at_rest, "both remedies").endswith(
        "none of the 3 finds the goal in 1,000,000 steps: none ends pinned at a rail, but the "
        "reward is paid only in a narrow band around the upright pole, which the actor has yet "
        "to reach.")
    some_pinned = _shown("sparse_k4_warmup10k_freed", [0, 1, 2], [[0.0] * 5] * 3,
                         [_episode(1.0), _episode(0.0), _episode(0.0)])
    assert remedies.whole_run_sentence(_thesis(), some_pinned, "both remedies").endswith(
        "none of the 3 finds the goal in 1,000,000 steps: 1 ends pinned at a rail, and the "
        "others have yet to reach a reward paid only in a narrow band around the upright pole.")


def test_an_actor_that_found_the_goal_and_lost_it_does_not_hold_it():
    lost = _shown("sparse_k4_warmup10k_freed", [0, 1], [[0, 2, 5, 6, -1], [0] * 5],
                  [_episode(0.0)] * 2)
    assert remedies.whole_run_sentence(_thesis(), lost, "both remedies").endswith(
        "With both remedies, 1 of the 2 finds the goal at some evaluation, yet none scores "
        "above an actor at rest at the last one: finding the goal is not enough to keep it "
        "there.")
    assert remedies.whole_run_sentence(lost, _freed(), "more").endswith(
        "With more, 1 of the 2 ends above an actor at rest's return at the last evaluation, "
        "against 0 without. 1 stays above it through the later half, against 0. From the same "
        "seeds, the change alone makes that difference in these trials.")
    assert remedies.whole_run_sentence(_freed(), _freed(), "nothing").endswith(
        "The change does not make more of them end above an actor at rest's return or hold "
        "the goal.")


def test_more_trials_at_the_goal_by_the_end_count_even_where_none_holds_it():
    # Evaluations at 0, 250k, 500k, 750k and 1M: the later half is the last three.
    one_holds = _shown("sparse_k4_warmup10k", [0, 1], [[0, -1, 5, 6, 7], [0] * 5],
                       [_episode(0.0)] * 2)
    dips = _shown("sparse_k4_warmup10k_freed", [0, 1], [[0, 0, 5, -1, 7], [0, 3, 2, -1, 2]],
                  [_episode(0.0)] * 2)
    ends_up = _shown("sparse_k4_warmup10k_freed", [0, 1], [[0, 0, 5, -1, 7], [0, 0, 0, 0, 0]],
                     [_episode(0.0)] * 2)
    nothing = _shown("sparse_k4_warmup10k", [0, 1], [[0] * 5] * 2, [_episode(0.0)] * 2)
    # Two end above rest against none, though neither holds the goal throughout.
    assert remedies.whole_run_sentence(nothing, dips, "both").endswith(
        "With both, 2 of the 2 end above an actor at rest's return at the last evaluation, "
        "against 0 without. 0 stay above it through the later half, against 0. From the same "
        "seeds, the change alone makes that difference in these trials.")
    # More at the goal by the end but fewer holding it: the sentence says the counts part.
    assert remedies.whole_run_sentence(one_holds, dips, "both").endswith(
        "With both, 2 of the 2 end above an actor at rest's return at the last evaluation, "
        "against 1 without. 0 stay above it through the later half, against 1. The two counts "
        "part, so the change does not help on both.")
    # As many at the goal by the end, and fewer holding it: no help.
    assert remedies.whole_run_sentence(one_holds, ends_up, "both").endswith(
        "The change does not make more of them end above an actor at rest's return or hold "
        "the goal.")


def test_runs_on_two_processor_models_are_not_called_the_change_alone():
    intel = _shown("sparse_k4_warmup10k_freed", [0, 1, 2],
                   [[0, -1, 5, 6, 7], [0, 3, -1, 0, 0], [0, 0, 0, 0, 0]],
                   [_episode(0.2, upright_steps=30), _episode(0.0), _episode(0.0)], device=INTEL)
    assert remedies.one_processor(_thesis(), _freed(), (0, 1, 2))
    assert not remedies.one_processor(_thesis(), intel, (0, 1, 2))
    text = remedies.whole_run_sentence(_thesis(), intel, "both remedies")
    assert text.startswith("The 3 trials both store ran 1,000,000 steps from the same seeds, "
                           "though not all on one processor model. Float rounding differs")
    assert text.endswith("through the later half, against 0. The runs are from the same seeds "
                         "but on different processor models, so the difference is not the "
                         "change's alone.")
    # A result that names no processor is not taken for one model.
    unknown = _shown("sparse_k4_warmup10k", [0, 1, 2], [[-30.0] * 5] * 3, [_episode(1.0)] * 3,
                     device=None)
    assert not remedies.one_processor(unknown, unknown, (0, 1, 2))
    # Only the groups that produced the named trials count.
    mixed = _freed()
    mixed.result.manifest["groups"] = [{"trials": [0, 1], "device": AMD},
                                       {"trials": [2], "device": INTEL}]
    assert remedies.one_processor(_thesis(), mixed, (0, 1))
    assert not remedies.one_processor(_thesis(), mixed, (0, 1, 2))
    # On an accelerator the arithmetic is the accelerator's, whatever the host's CPU.
    gpu = {"platform": "gpu", "device_kind": "NVIDIA H100", "cpu": "AMD EPYC"}
    assert manifest.processor_model(gpu) == "NVIDIA H100"
    assert manifest.processor_platform(gpu) == "gpu" and manifest.processor_platform(None) is None
    assert manifest.processor_model({"platform": "cpu", "device_kind": "cpu", "cpu": "AMD EPYC"}) \
        == "AMD EPYC"
    assert manifest.processor_model(None) is None
    # A record without a platform says it through its device kind.
    assert manifest.processor_model({"device_kind": "NVIDIA H100", "cpu": "AMD EPYC"}) == "NVIDIA H100"
    assert manifest.processor_model({"cpu": "AMD EPYC"}) == "AMD EPYC"
    mixed.result.manifest["groups"] = [{"trials": [0, 1, 2], "device": gpu}]
    assert not remedies.one_processor(_thesis(), mixed, (0, 1))


def test_results_of_different_profiles_are_not_compared():
    smoke = _shown("sparse_k4_warmup10k_freed", [0, 1], [[0] * 5] * 2, [_episode(0.0)] * 2,
                   profile="smoke")
    assert remedies.shared_trials(_thesis(), smoke) == ()
    assert remedies.whole_run_sentence(_thesis(), smoke, "both remedies") == (
        "The comparison waits for results of one profile: without both remedies the page "
        "shows the full profile's, with it the smoke profile's.")


def test_only_the_same_sparse_task_is_compared():
    baseline = _shown("baseline", [0], [[0] * 5], [_episode(0.0)])
    with pytest.raises(ValueError, match="before: a result of the sparse reward.*'swingup'"):
        remedies.whole_run_sentence(baseline, _freed(), "both remedies")
    k1 = _shown("sparse_k1_warmup10k", [0], [[0] * 5], [_episode(0.0)])
    with pytest.raises(ValueError, match="after: the same task as before"):
        remedies.whole_run_sentence(_thesis(), k1, "both remedies")


def test_the_figure_draws_each_trial_in_one_colour_in_every_panel():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ddpg import book

    fig = book.paired_trials_figure([("thesis", _thesis()), ("freed", _freed())], (0, 1, 2, 3),
                                    rest=remedies.REST_RETURN)
    left, right = fig.axes
    assert [line.get_label() for line in left.lines[:4]] == [f"trial {t}" for t in range(4)]
    # Trial 3 is not stored on the right: three lines, then the dotted rest.
    assert [line.get_label() for line in right.lines[:3]] == [f"trial {t}" for t in range(3)]
    assert len(right.lines) == 4 and right.lines[-1].get_linestyle() == ":"
    assert [line.get_color() for line in left.lines[:3]] == [l.get_color() for l in right.lines[:3]]
    np.testing.assert_allclose(right.lines[0].get_ydata(), [0, -1, 5, 6, 7])
    plt.close(fig)
