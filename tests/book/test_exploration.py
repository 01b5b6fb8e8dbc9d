"""The reach of the warm-up's exploration, as the book reads it, on hand-built results: the
shares and counts are exact, and a replay that is not the run's own gives no count."""
import dataclasses

import numpy as np

from ddpg.book.forensics import exploration
from ddpg.experiments.registry import load_registry
from ddpg.experiments.store import ExperimentResult


def _found(band, returns, least):
    registry = load_registry()
    analysis = registry.resolve_analysis("exploration_reach")
    analysis = dataclasses.replace(analysis, trials=(0, 1), episodes=2)
    names = ("own", "uniform")
    found = {"analysis": analysis, "trials": np.array([0, 1]), "explorations": np.array(names)}
    for name in names:
        found[f"{name}_band_steps"] = np.asarray(band)
        found[f"{name}_returns"] = np.asarray(returns, np.float32)
        found[f"{name}_least_angle"] = np.asarray(least)
        found[f"{name}_best_cos"] = np.cos(np.asarray(least))
    return found


def _run(name, train_returns, trials=(0, 1)):
    experiment = load_registry().resolve(name, "full")
    return ExperimentResult(experiment, {"train_returns": np.asarray(train_returns, np.float32)},
                            {"trials": list(trials)}, None)


BAND = [[0, 3, 0] + [0] * 97, [0, 0, 0] + [1] * 97]       # (trials, 100 episodes of 1000)
COST = [5.0, 6.5]                                          # each trial's action cost per episode
RETURNS = [[4 * b - c for b in row] for row, c in zip(BAND, COST)]  # at k = 4
LEAST = [[3.0, 0.005, 0.2] + [0.5] * 97, [0.02, 0.3, 0.1] + [0.005] * 97]


def test_shares_and_steps_in_the_band_are_counted_over_the_declared_episodes():
    rows = exploration.reach_rows(_found(BAND, RETURNS, LEAST))
    own = rows[0]
    # The first two episodes of each trial: 1 of 4 entered the band, with 3 steps.
    assert own["episodes"] == 4 and own["entered the band (episodes)"] == 1
    assert own["entered the band"] == 0.25
    assert own["steps in the band (mean)"] == 0.75 and own["steps in the band (median)"] == 0
    assert exploration.reach_sentence(_found(BAND, RETURNS, LEAST)).startswith("Of the 4 episodes of ")
    assert ", 1 (25%) entered the band at least once." in exploration.reach_sentence(
        _found(BAND, RETURNS, LEAST))
    nothing = _found(np.zeros((2, 100), int), RETURNS, LEAST)
    assert exploration.reach_sentence(nothing).startswith("No episode of")


def test_a_runs_rewarded_transitions_are_counted_where_its_returns_are_the_replays():
    found = _found(BAND, RETURNS, LEAST)
    # k = 4, 10k warm-up: its first 10 episodes; k = 1: the same steps paid 1 each.
    k4 = _run("sparse_k4_warmup10k", np.asarray(RETURNS)[:, :10])
    check = exploration.warmup_check(found, k4)
    assert check["same_run"] and check["agree"].all() and check["edge_steps"] == 0
    assert check["counts"].tolist() == [3, 7]
    k1 = _run("sparse_k1_warmup10k", (np.asarray(BAND) * 1.0 - np.asarray(COST)[:, None])[:, :10])
    check = exploration.warmup_check(found, k1)
    assert check["same_run"] and check["agree"].all() and check["counts"].tolist() == [3, 7]
    # One step on the band's edge rounded the other way in the run: its return is k more.
    edge = np.asarray(RETURNS)[:, :10].copy()
    edge[1, 4] += 4.0
    check = exploration.warmup_check(found, _run("sparse_k4_warmup10k", edge))
    assert check["same_run"] and check["agree"].tolist() == [True, False]
    assert check["edge_steps"] == 1
    # Returns that are not those of the replayed warm-up (another seed's, say): no count.
    other = _run("sparse_k4_warmup10k", np.asarray(RETURNS)[::-1, :10])
    assert not exploration.warmup_check(found, other)["same_run"]
    rows = exploration.replay_rows(found, {"k4": k4, "edge": _run("sparse_k4_warmup10k", edge),
                                           "other": other})
    assert rows[0]["rewarded transitions (median)"] == "5"
    assert rows[0]["trials whose returns agree"] == "2 of 2"
    assert rows[1]["trials whose returns agree"] == "1 of 2; 1 step on the band's edge differs"
    assert rows[2]["rewarded transitions (median)"] == "-"
    assert rows[2]["trials whose returns agree"] == "none: another run"


def test_the_setup_says_what_is_replayed_and_beside_which_explorations():
    setup = exploration.reach_setup(_found(BAND, RETURNS, LEAST))
    assert setup.startswith("The first 2 episodes of each of the 2 trials' warm-ups (sparse "
                            "reward, k = 4, warm-up 100,000) are replayed from their seeds")
    assert " Beside them run 1 other exploration: uniform random actions." in setup
    assert setup.endswith(" Uniform random actions are the warm-up of TD3's and Spinning Up's code.")
