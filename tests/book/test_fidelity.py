"""The fidelity chapter's measures, on hand-built results."""
import numpy as np
import pytest

from ddpg.book import bridge, budgets, pilots, reward_objective
from ddpg.book.measures import trial_returns
from ddpg.experiments import analyses as analysis, store
from ddpg.experiments.registry import load_registry
from ddpg.experiments.store import ExperimentResult

SPEC = {"kind": "reward_objective", "control_timesteps": [0.01, 0.05], "episode_seconds": 1,
        "discounts": [0.99, 1.0],
        "rewards": [{"reward": "handcrafted"},
                    {"reward": "handcrafted", "params": {"spin_cost": 0.05}},
                    {"reward": "handcrafted", "params": {"spin_cost": 0.0}},
                    {"reward": "sparse", "params": {"magnitude": 4.0}}]}


def _result(returns):
    spec = analysis.resolve("x", SPEC, "test")
    return {"analysis": spec, "returns": np.asarray(returns, float),
            "hanging_still": np.full(np.shape(returns)[:3], -50.0)}


def test_critical_spin_weight_is_the_largest_at_which_the_swing_up_wins():
    returns = np.zeros((2, 4, 2, 2))
    returns[..., 1] = -50.0                       # staying down
    returns[0, :, 0, 0] = [-80.0, -45.0, -10.0, 20.0]  # 0.01 s, gamma 0.99: spin 0.2 loses
    returns[1, :, 0, 0] = [-20.0, -15.0, -5.0, 20.0]   # 0.05 s: all swing-ups win
    returns[:, :, 1, 0] = -60.0                   # gamma 1: nothing wins
    result = _result(returns)
    assert reward_objective.critical_spin_weight(result, 0.01, 0.99) == 0.05
    assert reward_objective.critical_spin_weight(result, 0.05, 0.99) == 0.2
    assert reward_objective.critical_spin_weight(result, 0.01, 1.0) is None
    thesis = reward_objective.thesis_reward_verdict(result, 0.01)
    assert (thesis.swing_up, thesis.never_up, thesis.asks_for_swing_up) == (-80.0, -50.0, False)
    assert reward_objective.thesis_reward_verdict(result, 0.05).asks_for_swing_up
    table = reward_objective.verdict_table(result)
    assert len(table) == 2 * 4 * 2
    assert (table["the objective asks for"] == "swing-up").sum() == 3 + 4


def _bridge_result(name, finals):
    experiment = load_registry().resolve(name, "pilot")
    steps = np.arange(3) * 100_000
    returns = np.zeros((len(finals), 3, 2))
    returns[:, 1] = np.asarray(finals)[:, None] / 2
    returns[:, 2] = np.asarray(finals)[:, None]
    return ExperimentResult(experiment, {"eval_steps": steps, "test_returns": returns}, {}, None)


def test_learning_measures_and_the_bridge_table():
    result = _bridge_result("bridge_stock", [900.0, 74.0, 700.0, 74.0])
    m = bridge.learning_measures(result)
    np.testing.assert_array_equal(m["learned"], [True, False, True, False])
    np.testing.assert_array_equal(m["first_above"], [100_000, np.nan, 200_000, np.nan])
    rows = [bridge.BridgeRow("stock", None, "bridge_stock", result),
            bridge.BridgeRow("thesis", "batch_32", "bridge_thesis-batch_32", None),
            bridge.BridgeRow("thesis", None, "bridge_thesis",
                             _bridge_result("bridge_thesis", [150.0, 140.0]))]
    table = bridge.bridge_table(rows).reset_index()
    assert list(table["learned"]) == ["2 of 4", "", "0 of 2"]
    assert table["median final return"][0] == f"{np.median([900, 74, 700, 74]):.0f}"
    # The median over the two trials that passed (100k and 200k), and how many they are.
    assert table[bridge.FIRST_ABOVE][0] == "150,000 (2 of 4 pass)"
    assert table[bridge.FIRST_ABOVE][2] == "never"
    assert table["trials"][1] == "not run yet"
    assert list(table["p against its end"]) == ["", "", ""]  # an end; a point not run; an end
    fig = bridge.bridge_figure(rows)
    assert len(fig.axes[0].patches) == 2  # one bar per point that ran


def test_the_bridge_findings_are_read_from_its_points():
    row = lambda side, change, name, finals: bridge.BridgeRow(  # noqa: E731
        side, change, name, None if finals is None else _bridge_result(name, finals))
    rows = [row("thesis", None, "bridge_thesis", [150.0, 150.0, 160.0, 140.0]),
            row("thesis", "tau_1e-3", "bridge_thesis-tau_1e-3", [150.0, 140.0]),  # 2 of 4
            row("thesis", "batch_32", "bridge_thesis-batch_32", [800.0, 150.0, 150.0, 150.0]),
            row("thesis", "critic_l2", "bridge_thesis-critic_l2", None),
            row("stock", None, "bridge_stock", [800.0, 900.0, 74.0, 850.0]),
            row("stock", "tau_1e-3", "bridge_stock+tau_1e-3", [100.0, 90.0, 80.0, 95.0])]
    text = bridge.bridge_findings(rows)
    assert "At the Table 4.1 end, 0 of 4 trials learned (median final return 150)." in text
    assert "2 of the 3 single stock values have run there, 1 of them only partly." in text
    assert ("With Table 4.1's minibatch size back at its stock value, 1 of 4 trials learned."
            in text)
    # 800/150/150/150 against 150/150/160/140: the ranks barely separate.
    assert "Undoing Table 4.1's minibatch size moves the median most: to 150 (0; rank-sum p = " \
        in text  # no sign on no change
    p = bridge.p_against_end(rows, rows[2])
    assert 0.3 < p <= 1.0 and bridge.p_against_end(rows, rows[0]) is None
    assert bridge.p_against_end(rows, rows[3]) is None  # not run
    assert "At the stock end, 3 of 4 trials learned (median 825)." in text
    # Complete: no "partly".
    assert "The only single Table 4.1 value has run there." in text
    # 100/90/80/95 against 800/900/74/850: 24 of the 70 splits are as far apart.
    assert ("Of these, Table 4.1's target update rate (median 92, p = 0.34) brings the median "
            "below the threshold.") in text
    # No sentence of the findings runs past the book's limit.
    assert max(len(s.split()) for s in text.split(". ")) <= 40
    assert bridge.bridge_takeaway(rows) == (
        "Undone alone at the Table 4.1 end (of the 2 run so far), only Table 4.1's minibatch "
        "size makes trials learn (1 of 4). Added alone at the stock end, only Table 4.1's "
        "target update rate brings the median final return below the threshold.")
    assert bridge.learning_changes(rows) == ["batch_32"]
    # 100/90/80/95: below the threshold, and no trial of the four learns.
    assert bridge.breaking_counts(rows) == [("tau_1e-3", 0, 4)]
    assert bridge.bridge_reward(rows) == "swingup"  # every point is dm_control's reward
    assert bridge.bridge_reward([row("thesis", "x", "bridge_thesis-x", None)]) is None
    assert bridge.bridge_findings([row("thesis", "x", "bridge_thesis-x", None)]) == \
        "No point of the bridge has run yet."
    assert bridge.bridge_takeaway([row("thesis", "x", "bridge_thesis-x", None)]) == \
        "No point of the bridge has run yet."
    assert bridge.bridge_status(rows) == (
        "So far 4 of the bridge's 6 points have all their trials stored, 1 has some of them "
        "and 1 has not run yet")
    damaged = rows[:3] + [bridge.BridgeRow("thesis", "critic_l2", "bridge_thesis-critic_l2", None,
                                        "bad checksum")]
    assert bridge.bridge_status(damaged) == (
        "So far 2 of the bridge's 4 points have all their trials stored, 1 has some of them "
        "and 1 is damaged")
    assert bridge.bridge_status([rows[0], rows[2]]) == \
        "All 2 points of the bridge have all their trials stored"
    # Where no single value makes Table 4.1 learn or breaks the stock end, it says so.
    calm = [rows[0], rows[1], rows[4], row("stock", "batch_32", "bridge_stock+batch_32",
                                           [800.0, 900.0, 74.0, 850.0])]
    assert bridge.bridge_takeaway(calm) == (
        "No single stock value makes Table 4.1 learn within the budget. Added alone at the "
        "stock end, no single Table 4.1 value brings the median final return below the "
        "threshold.")


def test_every_change_of_the_bridge_has_a_name_for_prose():
    changes = {c for p in load_registry().bridges["bridge"] if p.change
               for c in p.change.split(" & ")}
    assert changes and changes <= set(bridge.CHANGE_NAMES)


def test_steps_to_learn_counts_a_trial_that_never_passes_as_beyond_the_budget():
    def row(change, finals):
        name = "bridge_stock" + (f"+{change}" if change else "")
        return bridge.BridgeRow("stock", change, name, _bridge_result(name, finals))

    end = row(None, [900.0, 900.0, 900.0, 74.0])        # 100k, 100k, 100k, never
    slow = row("tau_1e-3", [900.0, 700.0, 700.0, 74.0])  # 100k, 200k, 200k, never
    stuck = row("batch_32", [900.0, 900.0, 74.0, 74.0])  # half never: beyond the budget
    assert bridge.steps_to_learn(end.result) == 100_000
    assert bridge.steps_to_learn(slow.result) == 200_000
    # A median over the passing trials alone would give batch_32 100k, faster than tau_1e-3.
    assert bridge.steps_to_learn(stuck.result) == np.inf
    assert bridge.slowdown_sentence(end, [slow, stuck]) == (
        "By the median step at which a trial first tests above the threshold, the stock end "
        "gets there at 100,000 steps. A trial that never does counts as beyond the budget, and "
        "the tests come every 100,000 steps. With Table 4.1's minibatch size, it is beyond the "
        "budget.")
    assert bridge.slowdown_sentence(end, [slow]).endswith(
        "With each single Table 4.1 value, it gets there within the budget.")
    table = bridge.slowdown_table(end, [slow, stuck])
    assert list(table.index) == ["(the stock end itself)", "+ Table 4.1's minibatch size",
                                 "+ Table 4.1's target update rate"]
    column = "median step of the first test above the threshold"
    assert list(table[column]) == ["100,000 steps", "beyond the budget", "200,000 steps"]
    assert list(table["against the stock end"]) == ["", "", "x2.0"]
    assert bridge.stock_points([end, slow, stuck]) == (end, [slow, stuck])


def test_the_critic_estimates_and_the_l2_sentence_come_from_the_stored_metrics():
    def with_q(name, finals, q):
        result = _bridge_result(name, finals)
        result.metrics["metric_q_mean"] = np.asarray(q, float)  # (trials, chunks)
        return result

    nan = np.nan
    end = with_q("bridge_thesis", [150.0, 140.0], [[nan, 2.0], [nan, 4.0]])
    undone = with_q("bridge_thesis-critic_l2", [600.0, 500.0], [[nan, 10.0], [nan, 30.0]])
    steps, q = bridge.critic_estimates(end)
    np.testing.assert_array_equal(steps, [100_000, 200_000])
    np.testing.assert_array_equal(q, [nan, 3.0])  # nan in the warm-up, then the median
    rows = [bridge.BridgeRow("thesis", None, "bridge_thesis", end),
            bridge.BridgeRow("thesis", "critic_l2", "bridge_thesis-critic_l2", undone),
            bridge.BridgeRow("stock", None, "bridge_stock", None)]
    assert bridge.critic_l2_finding(rows) == (
        "At the Table 4.1 end, the critic's median mean estimate at the end of the budget is "
        "lower with the critic's L2 weight decay than without it, and so is the median final "
        "return.")
    table = bridge.critic_l2_table(rows)
    assert list(table.index) == ["the Table 4.1 end"]  # the stock end has not run
    assert list(table.loc["the Table 4.1 end"]) == ["3.0", "20.0", "145", "550"]
    assert bridge.critic_l2_finding(rows[2:]) == "" and bridge.critic_l2_table(rows[2:]).empty
    # The stock end with the L2 added: a higher estimate there, a lower final return.
    stock = with_q("bridge_stock", [800.0, 700.0], [[nan, 40.0], [nan, 40.0]])
    added = with_q("bridge_stock+critic_l2", [500.0, 400.0], [[nan, 50.0], [nan, 50.0]])
    both = rows[:2] + [bridge.BridgeRow("stock", None, "bridge_stock", stock),
                       bridge.BridgeRow("stock", "critic_l2", "bridge_stock+critic_l2", added)]
    assert bridge.critic_l2_finding(both).endswith(
        "At the stock end, the critic's median mean estimate at the end of the budget is higher "
        "with the critic's L2 weight decay than without it, while the median final return is "
        "lower.")
    fig = bridge.bridge_curves(rows)
    assert [len(ax.lines) for ax in fig.axes] == [3, 2]  # two points and the threshold line


def test_a_pair_is_reported_apart_from_the_single_changes():
    def row(side, change, name, finals):
        return bridge.BridgeRow(side, change, name, _bridge_result(name, finals))

    rows = [row("thesis", None, "bridge_thesis", [150.0, 150.0, 160.0, 140.0]),
            row("thesis", "critic_l2", "bridge_thesis-critic_l2", [600.0, 500.0, 150.0, 150.0]),
            row("thesis", "critic_l2 & tau_1e-3", "bridge_thesis-critic_l2-tau_1e-3",
                [800.0, 700.0, 900.0, 150.0])]
    assert rows[2].changes == ("critic_l2", "tau_1e-3")
    text = bridge.bridge_findings(rows)
    assert "The only single stock value has run there." in text  # the pair is not counted
    assert ("With the critic's L2 weight decay and Table 4.1's target update rate undone "
            "together, 3 of 4 trials learned (median 750).") in text
    table = bridge.bridge_table(rows).reset_index()
    assert list(table["change"])[2] == ("- the critic's L2 weight decay and target update rate "
                                         "(stock values)")


def _pilot_result(name, held, trials=4):
    """A pilot's result whose first `held` trials end holding the pole up (angle 0) and the
    others hanging (angle 1); returns 100 for a hold, -100 otherwise, over 12 evaluations."""
    experiment = load_registry().resolve(name, "pilot")
    evals, steps = 12, 20
    trajectories = np.zeros((trials, evals, steps, 3), np.float32)
    trajectories[held:, :, :, 2] = 1.0
    finals = np.where(np.arange(trials) < held, 100.0, -100.0)
    returns = np.repeat(finals[:, None, None], evals, 1).repeat(2, 2)
    return ExperimentResult(experiment, {"eval_steps": np.arange(evals) * 10_000,
                                         "test_returns": returns,
                                         "test_trajectories": trajectories},
                            {"trials": list(range(trials))}, None)


def _title(name):
    """A pilot's title as a sentence names it."""
    return pilots.title_of(load_registry().resolve(name, "pilot"))


def _setting(name):
    """A pilot's title as a table's row names it."""
    return load_registry().resolve(name, "pilot").title


def _pilot_rows(held: dict, trials: dict | None = None):
    trials = trials or {}
    rows = []
    for name in pilots.PILOTS + pilots.DEVIATION_PILOTS:
        result = None if held.get(name) is None else _pilot_result(name, held[name],
                                                                   trials.get(name, 4))
        rows.append(pilots.PilotRow(load_registry().resolve(name, "pilot"), result, None,
                                 name in pilots.DEVIATION_PILOTS))
    return rows


def test_the_settings_budgets_come_from_its_pilots_curve_by_the_rule(monkeypatch):
    from ddpg.experiments.registry import Setting

    registry = load_registry()
    pilot = pilots.PILOTS[0]  # the handcrafted reward
    # An experiment on that reward with Table 4.1's warm-up: the reference's literal twin,
    # which keeps the thesis's reward whatever setting is recorded.
    same = "baseline_literal"
    assert registry.resolve(same, "full").task.reward == "handcrafted"
    registry.setting = Setting(pilot, "a reason.", (same, "sparse_k1_warmup10k"))
    rows = _pilot_rows({pilot: 2})
    # A curve that climbs for 200k steps and then stays: settled at 200k, budget 250k.
    result = rows[0].result
    result.metrics["eval_steps"] = np.arange(12) * 50_000
    climb = np.minimum(np.asarray(result.eval_steps, float), 200_000) / 1000.0
    result.metrics["test_returns"] = np.repeat(climb[None, :, None], 4, 0).repeat(2, 2)
    curve = budgets.settling(result.eval_steps, trial_returns(result), 50_000)
    assert curve.settled_step == 200_000
    # Only the experiments on the pilot's own reward take its budget; the sparse one has none.
    assert budgets.setting_budgets(registry, rows) == {same: 250_000}
    assert budgets.setting_budget_takeaway(registry, rows) == (
        "The chosen pilot's curve is settled by 200,000 steps. The rule gives 250,000 steps "
        "per trial to 1 experiment on the pilot's reward.")
    assert budgets.setting_budget_sentence(registry, rows) == (
        "The 1 experiment on a reward of its own keeps its declared budget.")
    table = budgets.setting_budget_table(registry, rows)
    assert table.loc["250,000", "experiments"] == same
    assert table.loc["declared (a reward of their own)", "experiments"] == "sparse_k1_warmup10k"
    # Still rising at the end: the most the rule allows.
    result.metrics["test_returns"] = np.repeat(
        np.asarray(result.eval_steps, float)[None, :, None] / 1000.0, 4, 0).repeat(2, 2)
    assert budgets.setting_budgets(registry, rows) == {same: budgets.MAX_BUDGET}
    assert budgets.setting_budget_takeaway(registry, rows) == (
        "The chosen pilot's curve is still moving at the end, so the rule caps the budget at "
        "its most. The rule gives 1,000,000 steps per trial to 1 experiment on the pilot's "
        "reward. A longer budget would have to be shown to pay.")
    # Budgets read off the first two trials, which settle, while the later two still rise:
    # the later ones are reported and move nothing.
    settled = np.repeat(climb[None, :, None], 2, 0).repeat(2, 2)
    result.metrics["test_returns"] = np.concatenate(
        [settled, 10.0 * result.metrics["test_returns"][2:]])
    registry.setting = Setting(pilot, "a reason.", (same, "sparse_k1_warmup10k"), budget_trials=2)
    assert budgets.setting_budgets(registry, rows) == {same: 250_000}
    assert budgets.setting_budget_takeaway(registry, rows).startswith(
        "The chosen pilot's curve is settled by 200,000 steps.")
    sentence = budgets.setting_budget_sentence(registry, rows)
    assert sentence.startswith("The budgets are read off the median curve of the pilot's "
                               "first 2 trials. Those were the trials stored when the full runs "
                               "began")
    assert " Read off all 4 of its trials stored now, the curve is still moving at the end." \
        in sentence
    monkeypatch.setattr(budgets, "load_stored", lambda *args: None)  # no reference stored
    curves = budgets.budget_table(registry, rows)
    assert len(curves) == 2  # the pilot's own curve and its budgets' trials
    assert curves.loc[pilot, "the rule gives (steps)"] == "more than 1,000,000"
    assert curves.loc[f"{pilot}, first 2 trials (the budgets')", "the rule gives (steps)"] == \
        "250,000"
    # No more trials stored than the budgets were read from: nothing more to say.
    registry.setting = Setting(pilot, "a reason.", (same,), budget_trials=4)
    assert "Read off all" not in budgets.setting_budget_sentence(registry, rows)
    # Budgets read off trials that are not stored: an error naming the field, not a guess.
    registry.setting = Setting(pilot, "a reason.", (same,), budget_trials=5)
    with pytest.raises(ValueError,
                       match=r"setting: budget_trials: .* trials 0-4 of .* \[0, 1, 2, 3\]"):
        budgets.setting_budgets(registry, rows)
    registry.setting = None
    assert budgets.setting_budgets(registry, rows) == {}
    assert budgets.setting_budget_sentence(registry, rows) == ""
    assert budgets.setting_budget_takeaway(registry, rows) == ""


def test_experiments_yaml_gives_the_setting_the_budgets_of_its_rule():
    """Once a setting is recorded, the budgets in experiments.yaml are the rule's."""
    registry = load_registry()
    wanted = budgets.setting_budgets(registry, pilots.pilot_rows(registry=registry))
    assert {name: registry.resolve(name, "full").run.total_steps for name in wanted} == wanted


def test_the_budgets_trials_are_those_stored_before_the_full_production_began():
    """What the book says of `budget_trials`, checked on the committed manifests: every
    pilot trial the budgets are read from finished before any full group of the setting
    started, so the budgets were the rule's when those results were made."""
    registry = load_registry()
    count = registry.setting.budget_trials
    pilot = store.inspect(registry.resolve(registry.setting.pilot, "pilot")).result
    read = [g for g in pilot.groups if any(t < count for t in g["trials"])]
    assert sorted(t for g in read for t in g["trials"] if t < count) == list(range(count))
    started = [g["started"] for name in registry.setting.experiments
               if (found := store.inspect(registry.resolve(name, "full")).result) is not None
               for g in found.groups]
    assert started and max(g["finished"] for g in read) < min(started)


def test_the_pilot_choice_follows_its_rule():
    first, spin, sparse = pilots.PILOTS
    deviation, fallback = pilots.DEVIATION_PILOTS
    # A setting learns when half its declared trials (4 here) hold the pole at the end.
    assert _pilot_rows({spin: 2})[1].verdict == "learns"
    assert _pilot_rows({spin: 1})[1].verdict == "fails"
    # A partial result is settled only where the missing trials cannot change the verdict.
    assert _pilot_rows({spin: 2}, {spin: 2})[1].verdict == "learns"  # >= 2 of 4 whatever
    assert _pilot_rows({spin: 1}, {spin: 2})[1].verdict is None      # 1 to 3 of 4
    assert _pilot_rows({spin: 0}, {spin: 2})[1].verdict is None      # 0 to 2 of 4
    assert _pilot_rows({spin: 0}, {spin: 3})[1].verdict == "fails"   # at most 1 of 4
    assert _pilot_rows({})[1].verdict is None                        # not run
    # The first learning candidate in order wins, whatever comes after it; it is named by
    # its title, not its identifier.
    chosen, why = pilots.pilot_choice(_pilot_rows({first: 0, spin: 3, sparse: 4, deviation: 4}))
    assert chosen.experiment.name == spin
    assert why == (f"Table 4.1 learns the swing-up on {_title(spin)}: 3 of 4 trials hold the "
                   "pole at the end.")
    assert spin not in why
    chosen, why = pilots.pilot_choice(_pilot_rows({first: 0, spin: 2}, {spin: 2}))
    assert chosen.experiment.name == spin and why.endswith(
        "2 of 2 trials run so far (of 4) hold the pole at the end.")
    # Nothing is chosen while an earlier candidate's verdict is open, even when a later one
    # learns: the earlier would win if it learned.
    chosen, why = pilots.pilot_choice(_pilot_rows({first: 0, spin: 4, deviation: 4}, {first: 2}))
    assert chosen is None and why == (f"No choice yet: Table 4.1 has learned on no candidate "
                                      f"before {_title(first)}, which has not run enough trials "
                                      "to say.")
    chosen, why = pilots.pilot_choice(_pilot_rows({first: 0, spin: 0, deviation: 4}))
    assert chosen is None and why.endswith(f"before {_title(sparse)}, which has not run yet.")
    # All candidates settled and none learned: the first deviation that learns, named as one,
    # again in order.
    chosen, why = pilots.pilot_choice(_pilot_rows({first: 0, spin: 1, sparse: 0, deviation: 3,
                                                fallback: 4}))
    assert chosen.experiment.name == deviation
    assert why == (f"Table 4.1 learns on none of the 3 candidates. It learns on a deviation, "
                   f"{_title(deviation)}: 3 of 4 trials hold the pole at the end. That setting "
                   "differs from Table 4.1 in the critic weight decay, 0 in place of Table "
                   "4.1's 0.01. The book names the setting as a deviation from the thesis.")
    chosen, why = pilots.pilot_choice(_pilot_rows({first: 0, spin: 1, sparse: 0, deviation: 0,
                                                fallback: 4}, {deviation: 2}))
    assert chosen is None and why.endswith(
        f"nor on any deviation before {_title(deviation)}, which has not run enough trials to "
        "say.")
    chosen, why = pilots.pilot_choice(_pilot_rows({first: 0, spin: 1, sparse: 0, deviation: 0,
                                                fallback: 2}, {deviation: 3}))
    assert chosen.experiment.name == fallback and "swing-up reward" in why
    chosen, why = pilots.pilot_choice(_pilot_rows({first: 0, spin: 1, sparse: 0, deviation: 1}))
    assert chosen is None and why.endswith(f"before {_title(fallback)}, which has not run yet.")
    chosen, why = pilots.pilot_choice(_pilot_rows({first: 0, spin: 1, sparse: 0, deviation: 1,
                                                fallback: 0}))
    assert chosen is None and why == (
        "Table 4.1 learns on none of the 3 candidates, nor on any of the 2 deviations.")


def test_the_pilot_table_and_findings_are_built_from_the_stored_results():
    first, spin, sparse = pilots.PILOTS
    rows = _pilot_rows({first: 1, spin: 3})
    table = pilots.pilot_table(rows)
    assert list(table.index)[0] == _setting(first) and "experiment" not in table.columns
    assert table.loc[_setting(first), "swing up / hold at the end"] == "1 / 1 of 4"
    # These hand-built curves are 110k steps of a 1M budget: only the last episode is late.
    assert table.loc[_setting(first), "held in the later half"] == "100%, 0%, 0%, 0%"
    assert table.loc[_setting(first), "turns over the top at the end"] == "0, 0, 0, 0"
    assert table.loc[_setting(sparse), "turns over the top at the end"] == ""
    assert table.loc[_setting(first), "median final return"] == "-100"
    assert table.loc[_setting(first), "hanging still scores"] == ""  # no analysis given
    assert table.loc[_setting(sparse), "trials"] == "not run yet"
    assert table.loc[_setting(pilots.DEVIATION_PILOTS[0]), "Table 4.1 but"] == "Critic weight decay 0"
    assert table.loc[_setting(first), "Table 4.1 but"] == ""
    # What hanging still scores, from the analysis (0.05 s, the thesis's reward, gamma 1).
    result = _result(np.zeros((2, 4, 2, 2)))
    result["hanging_still"][1, 0, 1] = -100.0
    assert pilots.pilot_table(rows, result).loc[_setting(first), "hanging still scores"] == "-100"
    text = pilots.pilot_findings(rows)
    assert text == (f"With {_title(first)}, 1 of 4 trials swing the pole up at the end and 1 "
                    f"holds it. With {_title(spin)}, 3 of 4 trials swing the pole up at the end "
                    "and 3 hold it.")
    assert pilots.pilot_findings(_pilot_rows({}))  == "No pilot setting has run yet."
    partial = _pilot_rows({first: 0, spin: 2}, {first: 2})
    assert pilots.pilot_findings(partial) == (
        f"On 1 of the 2 pilots run, no trial holds the pole at the end. With {_title(spin)}, 2 "
        "of 4 trials swing the pole up at the end and 2 hold it.")
    assert pilots.pilot_table(partial).loc[_setting(first), "trials"] == "2 of 4"
    assert "the 2 trials run so far (of 4)" in pilots.pilot_findings(
        _pilot_rows({first: 1}, {first: 2}))


def test_the_objective_finding_states_both_steps_and_the_critical_weight():
    returns = np.zeros((2, 4, 2, 2))
    returns[..., 1] = -50.0
    returns[0, :, 0, 0] = [-80.0, -45.0, -10.0, 20.0]  # 0.01 s: the thesis's reward loses
    returns[1, :, 0, 0] = [-20.0, -15.0, -5.0, 20.0]   # 0.05 s: it wins
    result = _result(returns)
    text = reward_objective.objective_finding(result)
    assert text == ("At dm_control's 0.01 s step and a discount of 0.99 per step, the thesis's "
                    "reward asks the pole to stay down. Lowering the spin weight to 0.05 makes "
                    "the swing-up the optimum there. At a 0.05 s step the thesis's own reward "
                    "asks for the swing-up.")
    # The returns behind those verdicts are the table's.
    table = reward_objective.thesis_reward_table(result)
    assert list(table.loc["0.01"]) == ["-80.0", "-50.0", "-30.0", "staying down", "0.05"]
    assert list(table.loc["0.05"]) == ["-20.0", "-50.0", "+30.0", "swing-up", "0.2"]
    figures = [("a", "handcrafted", {}), ("b", "sparse", {"magnitude": 4.0}),
               ("c", "sparse", {"magnitude": 1.0})]
    asks = reward_objective.figure_table(result, figures, 0.01)["the objective asks for"]
    assert list(asks) == ["staying down", "swing-up", "(not analysed)"]
    returns[:, :3, 0, 0] = -60.0  # no spin weight wins at either step
    assert "No swept spin weight makes the swing-up the optimum there." in \
        reward_objective.objective_finding(_result(returns))


def test_the_worth_of_a_constant_reward_over_a_replay_memory():
    # Three steps at discount 0.5: 1, 1.5 and 1.75 steps' worth before the (terminal) end.
    assert np.isclose(pilots.replay_value_of_constant_reward(-1.0, 3, 0.5, "terminal"), -4.25 / 3)
    assert np.isclose(pilots.replay_value_of_constant_reward(-1.0, 3, 0.5, "bootstrap"), -2.0)
    assert np.isclose(pilots.replay_value_of_constant_reward(-1.0, 3, 1.0, "terminal"), -2.0)
    with pytest.raises(ValueError, match="discount: a bootstrapped time limit needs"):
        pilots.replay_value_of_constant_reward(-1.0, 3, 1.0, "bootstrap")


def test_the_critic_finding_compares_its_estimate_with_hanging_still():
    first, spin, _ = pilots.PILOTS
    deviation = pilots.DEVIATION_PILOTS[0]
    returns = np.zeros((2, 4, 2, 2))
    returns[1, 0, 0] = [-23.0, -49.0]  # 0.05 s, the thesis's reward, gamma 0.99: swing-up wins
    analysis_result = _result(returns)
    analysis_result["hanging_still"][1, 0, 1] = -100.0  # hanging still over 200 steps
    rows = _pilot_rows({first: 0, spin: 0, deviation: 0})
    worth = pilots.replay_value_of_constant_reward(-0.5, 200, 0.99, "terminal")
    assert np.isclose(worth, -28.6, atol=0.05)
    estimates = {first: -28.4, spin: -50.0, deviation: -40.0}
    for row in rows:
        if row.result is not None:
            row.result.metrics["metric_q_mean"] = np.full((4, 11), estimates[row.experiment.name])
    table = pilots.pilot_critic_table(rows, analysis_result)
    # The spin pilot's setting is not in this analysis: left out.
    assert list(table.index) == [_setting(first), _setting(deviation)]
    assert list(table.loc[_setting(first)]) == ["-28.4", "-28.6", "yes", "yes"]
    assert list(table.loc[_setting(deviation)]) == ["-40.0", "-28.6", "no", "yes"]
    assert list(table.columns)[2] == "within 10%"
    assert pilots.pilot_critic_finding(rows, analysis_result) == (
        f"The critic's estimate at the end is within 10% of hanging still's worth on "
        f"{_title(first)}. There the critic has learned the value of staying down, and the "
        "policy it values is the one the agent follows. What fails is not the critic's "
        "estimate but the search for a better policy, since the analysis finds a swing-up "
        "worth more there.")
    rows[0].result.metrics["metric_q_mean"][:] = -20.0
    assert pilots.pilot_critic_finding(rows, analysis_result) == (
        "On none do they agree: no pilot's critic is valuing hanging still.")
    assert pilots.pilot_critic_finding(rows, None) == ""
    assert pilots.pilot_critic_table(rows, None).empty


def test_the_exploration_finding_sets_the_best_training_episode_against_the_analysis():
    first, spin, _ = pilots.PILOTS
    returns = np.zeros((2, 4, 2, 2))
    returns[1, 0, 1] = [8.0, -100.0]  # 0.05 s, the thesis's reward, undiscounted
    analysis_result = _result(returns)
    analysis_result["hanging_still"][1, 0, 1] = -100.0
    rows = _pilot_rows({first: 0, spin: 0})
    train = np.full((4, 5000), -150.0)
    train[2, 17] = -60.0
    rows[0].result.metrics["train_returns"] = train
    rows[1].result.metrics["train_returns"] = np.zeros((4, 1000))  # not in this analysis
    table = pilots.pilot_exploration_table(rows, analysis_result)
    assert list(table.index) == [_setting(first)]
    assert list(table.loc[_setting(first)]) == ["-60", "4 x 5,000", "8", "-100", "no"]
    assert pilots.pilot_exploration_finding(rows, analysis_result).startswith(
        f"On {_title(first)}, no training episode came halfway from hanging still to the "
        "swing-up.")
    train[2, 17] = -46.0  # halfway is -46
    assert pilots.pilot_exploration_finding(rows, analysis_result) == (
        "On every pilot, some training episode came at least halfway from hanging still to the "
        "swing-up.")
    assert pilots.pilot_exploration_table(rows, analysis_result).loc[_setting(first)].iloc[-1] == "yes"
    assert pilots.pilot_exploration_finding(rows, None) == ""


def test_a_task_that_spells_out_a_default_parameter_finds_its_analysis_setting():
    from tasks.config import TaskConfig

    result = _result(np.zeros((2, 4, 2, 2)))
    result["hanging_still"][1, 0, 1] = -100.0  # 0.05 s, the thesis's reward, undiscounted
    result["hanging_still"][0, 3, 1] = 0.0     # 0.01 s, sparse with k = 4
    spelled = TaskConfig(reward="handcrafted", reward_params={"spin_cost": 0.2},
                         control_timestep=0.05, episode_length=200)
    assert pilots.hanging_return(result, spelled) == -100.0
    sparse = TaskConfig(reward="sparse", reward_params={"magnitude": 4.0, "threshold": 0.01})
    assert pilots.hanging_return(result, sparse) == 0.0
    other = TaskConfig(reward="sparse", reward_params={"magnitude": 4.0, "threshold": 0.1})
    assert pilots.hanging_return(result, other) is None


def test_the_setting_check_compares_experiments_yaml_with_the_rule():
    from ddpg.experiments.registry import Setting

    first, spin, sparse = pilots.PILOTS
    registry = load_registry()
    undecided = _pilot_rows({first: 0, spin: 0}, {spin: 2})
    decided = _pilot_rows({first: 0, spin: 3})
    registry.setting = None
    assert pilots.setting_check(registry, undecided).startswith(
        "experiments.yaml records no setting")
    assert pilots.setting_check(registry, decided).startswith(
        f"The rule has chosen {_title(spin)}, but")
    registry.setting = Setting(spin, "the rule's first learning candidate.", ("baseline", "dqn"))
    # A count, not the experiments' names: the status page's glossary lists them.
    assert pilots.setting_check(registry, decided) == (
        "experiments.yaml records it as the setting of 2 experiments.")
    assert pilots.setting_check(registry, undecided) == (
        f"experiments.yaml records {_title(spin)} as the setting, which is not the rule's "
        "choice (none yet). Its 2 experiments run on a setting the pilots do not support.")


def test_experiments_yaml_records_the_setting_the_committed_pilots_choose():
    """The committed pilot results and experiments.yaml agree: a result that settles the
    choice must land with the setting it implies (and none is recorded before)."""
    chosen = pilots.pilot_choice(pilots.pilot_rows())[0]
    declared = load_registry().setting
    assert (None if declared is None else declared.pilot) == (
        None if chosen is None else chosen.experiment.name)


def test_the_evaluation_says_which_setting_its_experiments_run_on():
    from ddpg.experiments.registry import Setting

    registry = load_registry()
    registry.setting = None
    assert pilots.evaluation_setting_sentence(registry).startswith(
        "These experiments run the thesis's settings literally")
    registry.setting = Setting(pilots.PILOTS[1], "the first candidate that learns.", ("baseline",))
    assert pilots.evaluation_setting_sentence(registry) == (
        "These experiments run on the task setting the pilot curves chose, the handcrafted "
        f"reward with spin weight 0.03, at 0.01 s per step ({pilots.PILOTS[1]}), wherever they do "
        "not set a field of their own; experiments.yaml gives the reason: the first candidate "
        "that learns.")


def test_the_reference_budget_check_reads_the_rule_off_the_references_own_curve(monkeypatch):
    registry = load_registry()
    experiment = registry.resolve("baseline", "full")  # 1M steps
    steps = np.arange(101) * 10_000

    def stored(curve, trials=10):
        returns = np.repeat(np.repeat(curve[None, :, None], trials, 0), 2, 2)
        return ExperimentResult(experiment, {"eval_steps": steps, "test_returns": returns},
                                {"trials": list(range(trials))}, None)

    found = {}
    monkeypatch.setattr(budgets, "load_stored", lambda name, profile, registry: found.get(name))
    assert budgets.reference_budget_sentence(registry) == ""
    assert budgets.budget_table(registry, []).empty
    title = pilots.title_of(experiment) + ("," if "," in experiment.title else "")
    # Up by 200k steps, then flat: inside the band from 180k, 250k by the rule, fewer than 1M.
    found["baseline"] = stored(np.minimum(steps, 200_000) / 1000.0, trials=4)
    assert budgets.reference_budget_sentence(registry) == (
        f"By the same rule, the full-profile curve (the 4 of 10 trials stored) of {title} is "
        "settled by 180,000 steps. That gives 250,000 steps: fewer than the 1,000,000 it ran.")
    reading = budgets.budget_table(registry, []).loc["baseline, full profile"]
    assert list(reading) == [4, "180,000", "200 +- 20", "+0 over 11 evaluations", "250,000"]
    found["baseline"] = stored(np.where(steps >= 990_000, 1000.0, 0.0))  # a jump at the end
    # The last 11 evaluations (a tenth of 101) average 1000 * 2 / 11 = 182 above the 11 before.
    assert budgets.reference_budget_sentence(registry) == (
        f"By the same rule, the full-profile curve (10 trials) of {title} is still moving at "
        "the end. Its 1,000,000 steps, the most the rule gives, may be too few, and its final "
        "returns may understate what the setting reaches.")
    reading = budgets.budget_table(registry, []).loc["baseline, full profile"]
    assert list(reading) == [10, "still moving", "667 +- 100", "+182 over 11 evaluations",
                             "more than 1,000,000"]




def test_the_reference_setting_names_each_changed_field_with_both_values_and_its_reward():
    from ddpg.book.claims import REWARD_NAMES

    reference = load_registry().resolve("baseline", "full")
    changes, reward = pilots.reference_setting()
    changed = pilots._changed_fields(reference)
    assert changed and changes.count(" in place of ") == len(changed)
    assert reward == REWARD_NAMES[reference.task.reward]
    # The thesis's text taken literally keeps every field of Table 4.1.
    assert pilots.differs_in_words(load_registry().resolve("baseline_literal", "full")) == "nothing"
