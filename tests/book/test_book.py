"""The book's measures and verdict rules, on hand-built results."""
import dataclasses

import numpy as np
import pytest

from ddpg import book
from ddpg.book import claims, glance
from ddpg.book.future_work.claims import as_hope
from ddpg.experiments.registry import load_registry
from ddpg.experiments.store import ExperimentResult

STEPS = 100


def _trajectory(angle_over_pi):
    t = np.zeros((STEPS, 3), np.float32)
    t[:, 2] = angle_over_pi
    return t


def test_balances_and_swings_up_read_the_normalised_angle():
    hanging = _trajectory(np.full(STEPS, 0.99))
    upright_at_the_end = _trajectory(np.r_[np.full(70, 0.99), np.full(30, 0.02)])
    passes_through = _trajectory(np.r_[np.full(50, 0.99), [0.05], np.full(49, -0.9)])
    assert not book.swings_up(hanging) and not book.balances(hanging)
    assert book.swings_up(upright_at_the_end) and book.balances(upright_at_the_end)
    assert book.swings_up(passes_through) and not book.balances(passes_through)


def _wrapped(angle):
    """An angle in radians as stored: over pi, wrapped to [-1, 1)."""
    return (np.asarray(angle) / np.pi + 1.0) % 2.0 - 1.0


def test_turns_over_top_count_the_poles_full_turns_and_nothing_else():
    from ddpg.book import measures

    t = np.linspace(0.0, 1.0, 1000)
    hanging = np.pi + 0.05 * np.sin(40 * t)  # jitter at the bottom, across the wrap
    assert measures.turns(_wrapped(hanging)) == 0
    # Three turns one way, then two the other: five.
    spin = np.pi + 2 * np.pi * np.r_[3 * t[:500] * 2, 3 - 2 * (t[500:] - 0.5) * 2]
    assert measures.turns(_wrapped(spin)) == 5
    # Up, balanced at the top with a wobble across upright, and nothing more: no turn.
    balanced = np.r_[np.linspace(np.pi, 0.0, 300), 0.05 * np.sin(np.linspace(0, 60, 700))]
    assert measures.turns(_wrapped(balanced)) == 0
    # Swings nearly over the top and back, twice: no turn. Over the top and down: one.
    swings = np.pi + 0.95 * np.pi * np.sin(4 * np.pi * t)
    assert measures.turns(_wrapped(swings)) == 0
    over = np.pi + np.linspace(0.0, 2 * np.pi, 1000)
    assert measures.turns(_wrapped(over)) == 1
    assert measures.turns_over_top(_trajectory(_wrapped(over)[::10])) == 1


def test_the_late_balance_share_counts_the_kept_episodes_of_the_later_half():
    experiment = load_registry().resolve("baseline", "smoke")  # 4,000 steps
    up, down = _trajectory(np.zeros(STEPS)), _trajectory(np.full(STEPS, 0.99))
    # Kept at 0, 1k, ..., 4k: the later half is 2k, 3k and 4k.
    trajectories = np.stack([np.stack([up, up, down, up, up]),     # 2 of 3
                             np.stack([up, up, down, down, up]),   # 1 of 3: only the last
                             np.stack([down] * 5)])
    metrics = {"eval_steps": np.arange(5) * 1000, "test_returns": np.zeros((3, 5, 1)),
               "test_trajectories": trajectories}
    result = ExperimentResult(experiment, metrics, {}, None)
    np.testing.assert_allclose(book.late_balance_share(result), [2 / 3, 1 / 3, 0])
    np.testing.assert_allclose(book.late_balance_share(result, since=1.0), [1, 1, 0])
    assert book.final_outcomes(result)["balances"].tolist() == [True, True, False]


def _shown(name, profile, balanced, final_return, initial_return=-500.0, trials=10):
    experiment = load_registry().resolve(name, profile)
    evaluations = 3
    trajectories = np.stack([
        np.stack([_trajectory(np.full(STEPS, 0.99))] * (evaluations - 1)
                 + [_trajectory(np.full(STEPS, 0.0 if i < balanced else 0.99))])
        for i in range(trials)])
    returns = np.full((trials, evaluations, 2), final_return, np.float32)
    returns[:, 0] = initial_return
    metrics = {"eval_steps": np.arange(evaluations) * 10, "test_returns": returns,
               "test_trajectories": trajectories}
    result = ExperimentResult(experiment, metrics, {}, None)
    return book.Shown(result, profile, "full")


def _all(profile, **balanced):
    names = ["baseline", "batch_norm_canonical", "batch_norm_ddpg_paper", "no_target_network",
             "no_replay", "sparse_k1_warmup10k", "sparse_k4_warmup10k", "sparse_k4_warmup50k",
             "sparse_k4_warmup100k", "reward_shift"]
    return {n: _shown(n, profile, balanced.get(n, 10), 400.0 if balanced.get(n, 10) >= 8 else 0.0,
                      initial_return=0.0 if n == "reward_shift" else -500.0)
            for n in names}


def test_verdicts_follow_the_stated_rules_on_full_results_only():
    shown = _all("full", baseline=9, batch_norm_canonical=0, batch_norm_ddpg_paper=1)
    rows = book.reproduction_rows(shown)
    verdicts = [r["verdict"] for r in rows]
    assert verdicts[0] == "reproduced"            # 9 of 10 trials balance
    assert rows[0]["measured"] == "9 of 10 trials balance"
    # Batch norm: nobody swings up in these hand-built episodes, so the claim fails.
    assert verdicts[1] == "not reproduced"
    assert verdicts[2] == "not reproduced"        # no target networks: as good as the reference
    shown["no_target_network"] = _shown("no_target_network", "full", 0, -300.0)
    row = book.reproduction_rows(shown)[2]
    assert row["verdict"] == "reproduced"  # now clearly worse
    # Every one of 10 trials below every one of the reference's 10: the smallest p-value
    # of the exact rank-sum test, 2 / C(20, 10).
    assert row["measured"] == ("median -300 vs reference lower quartile 400 (rank-sum "
                               f"p = {2 / 184_756:.2g}, 10 vs 10 trials)")
    smoke = book.reproduction_rows(_all("smoke"))
    assert all(r["verdict"].startswith("not tested (smoke profile") for r in smoke)
    # A comparison with one run full and one smoke counts the smoke one, not "full, smoke".
    shown["no_target_network"] = _shown("no_target_network", "smoke", 0, -300.0)
    row = book.reproduction_rows(shown)[2]
    assert row["verdict"] == "not tested (smoke profile for 1 of the 2 runs it compares)"
    assert glance.short_verdict(row["verdict"])[0] == "not tested (smoke profile for 1 of the 2 runs it compares)"
    # A partial run among those compared is counted by the claim's label for it, not by
    # its experiment's name.
    shown["no_target_network"] = _shown("no_target_network", "full", 0, -300.0)
    shown["no_target_network"].result.manifest["trials"] = list(range(8))
    row = book.reproduction_rows(shown)[2]
    assert row["verdict"] == "reproduced (provisional: no target networks has 8 of 10 trials)"
    assert glance.short_verdict(row["verdict"])[0] == (
        "reproduced (no target networks has 8 of 10 trials so far)")
    shown["baseline"].result.manifest["trials"] = list(range(4))
    row = book.reproduction_rows(shown)[2]
    assert row["verdict"] == ("reproduced (provisional: no target networks has 8 of 10 and the "
                              "reference has 4 of 10 trials)")
    assert as_hope(row["verdict"]) == ("holds (provisional: no target networks has 8 "
                                              "of 10 and the reference has 4 of 10 trials)")
    assert as_hope("not reproduced") == "does not hold"
    assert as_hope("not tested (smoke profile)") == "not tested (smoke profile)"
    # A claim without labels counts its partial runs.
    unlabelled = dataclasses.replace(claims.CLAIMS[2], labels=())
    assert claims.decide(unlabelled, shown)[0] == (
        "reproduced (provisional: 2 compared runs have 8 of 10 and 4 of 10 trials)")


def test_the_reward_bias_claim_reads_which_reward_starts_at_zero_off_the_data():
    """Section 5.1: the reward that is negative at the start learned more consistently than
    the one shifted to a zero start. Which experiment is which comes from the initial
    returns, so the rule holds whichever of the two the chosen setting shifts."""
    (row,) = [r for r in book.reproduction_rows(_all("full")) if "(section 5.1)" in r["claim of the thesis"]]
    assert row["verdict"] == "not reproduced"  # both balance in every trial: no difference
    shown = _all("full", reward_shift=3, baseline=9)
    (row,) = [r for r in book.reproduction_rows(shown) if "(section 5.1)" in r["claim of the thesis"]]
    assert row["verdict"] == "reproduced"
    assert row["measured"].startswith("9 of 10 trials balance with the negative start (the "
                                      "unshifted reward")
    assert "vs 3 of 10 with the zero start (the reward shifted by -0.5, initial median 0)" in \
        row["measured"]
    # Beside the rule, the final returns on one scale: reward_shift's 0 is 500 without its
    # shift of -0.5 on each of 1000 steps, above every one of the baseline's 400s.
    assert book.reward_offset(shown["reward_shift"].result) == -500.0
    assert book.reward_offset(shown["baseline"].result) == 0.0
    assert row["measured"].endswith(
        f"final returns without the shift, median 400 vs 500 (rank-sum p = {2 / 184_756:.2g}, "
        "10 vs 10 trials)")
    # The roles swap when the shift is the one that starts below zero.
    shown["reward_shift"] = _shown("reward_shift", "full", 3, 0.0, initial_return=-500.0)
    shown["baseline"] = _shown("baseline", "full", 9, 400.0, initial_return=-1.0)
    (row,) = [r for r in book.reproduction_rows(shown) if "(section 5.1)" in r["claim of the thesis"]]
    assert row["verdict"] == "not reproduced"
    assert row["measured"].startswith("3 of 10 trials balance with the negative start (the "
                                      "reward shifted by -0.5")


def test_the_sparse_claims_count_upright_steps_not_the_return_over_k():
    """Both sparse settings pinned at a rail: each scores the whole episode's action cost,
    -30 whatever k is. Over k that is -7.5 at k = 4 against -30 at k = 1, an improvement
    that is nothing but the unscaled action cost; in upright steps it is 0 against 0."""
    (claim,) = [c for c in book.CLAIMS if c.text.startswith("Raising the sparse reward to k = 4")]
    shown = {name: _shown(name, "full", 0, -30.0, initial_return=0.0)  # hanging: 0.99
             for name in claim.experiments}
    assert claim.check(shown) == (False, "median steps in the upright band in the last test "
                                         "episode: 0 (k = 4) vs 0 (k = 1)")
    # Inside the band (|s1| < 0.01 rad, i.e. |s1 / pi| < 0.00318) for the last 30 steps of
    # 6 of the 10 k = 4 trials; the others at 0.05 pi (9 degrees), upright by the book's
    # 0.1 pi but far outside the band.
    four = shown["sparse_k4_warmup10k"].result.test_trajectories
    four[:6, -1, -30:, 2] = 0.003
    four[6:, -1, -30:, 2] = 0.05
    assert book.upright_band_steps(shown["sparse_k4_warmup10k"].result).tolist() == [30] * 6 + [0] * 4
    assert claim.check(shown) == (True, "median steps in the upright band in the last test "
                                        "episode: 30 (k = 4) vs 0 (k = 1)")
    # The warm-up claim counts the same way: pinned (-30) against doing nothing (0) is a
    # higher return but no step nearer the goal.
    (warmup,) = [c for c in book.CLAIMS if c.text.startswith("A longer warm-up")]
    shown = {name: _shown(name, "full", 0, ret, initial_return=0.0)
             for name, ret in zip(warmup.experiments, (-30.0, 0.0))}
    assert warmup.check(shown) == (False, "median steps in the upright band in the last test "
                                          "episode: 0 (50k) vs 0 (10k)")
    assert book.upright_band(shown["sparse_k4_warmup10k"].result) == 0.01
    with pytest.raises(ValueError, match="baseline has reward 'swingup'; allowed: 'sparse'"):
        book.upright_band_steps(_shown("baseline", "full", 0, 0.0).result)


def _over_budget(name, balanced_per_evaluation, final_return=400.0, trials=10, early=2):
    """A full-profile result kept at `early` evenly spaced evaluations before half its budget
    (none balancing) and at one per count from half of it to all of it, with the given
    number of trials balancing at each: by default at 0, 1/4, 1/2, 3/4 and all of it."""
    experiment = load_registry().resolve(name, "full")
    counts = [0] * early + list(balanced_per_evaluation)
    steps = np.linspace(0, experiment.run.total_steps, len(counts)).astype(int)
    up, down = _trajectory(np.zeros(STEPS)), _trajectory(np.full(STEPS, 0.99))
    trajectories = np.stack([np.stack([up if trial < n else down for n in counts])
                             for trial in range(trials)])
    returns = np.full((trials, len(counts), 2), final_return, np.float32)
    returns[:, 0] = -500.0
    metrics = {"eval_steps": steps, "test_returns": returns, "test_trajectories": trajectories,
               "trajectory_steps": steps}
    return book.Shown(ExperimentResult(experiment, metrics, {}, None), "full", "full")


def test_the_later_half_column_counts_every_trials_balanced_tests():
    from ddpg.book.measures import LATE_COLUMN, late_balance_text

    # 10, 8 and 5 of the 10 trials balance at the 3 later-half tests: 23 of 30, where a
    # median over trials would read 2.5 of 3.
    result = _over_budget("baseline", [10, 8, 5]).result
    assert late_balance_text(result) == "23 of 30"
    assert book.measures.outcome_rows([("run", result)])[0][LATE_COLUMN] == "23 of 30"
    assert late_balance_text(_over_budget("baseline", [10, 10, 9], trials=2).result) == "6 of 6"


def test_the_trajectory_spacing_is_the_median_gap_and_none_for_a_single_kept_test():
    from types import SimpleNamespace

    spacing = book.measures.trajectory_spacing
    assert spacing(SimpleNamespace(trajectory_steps=np.array([0, 100, 200, 300, 500]))) == 100
    assert spacing(SimpleNamespace(trajectory_steps=np.array([5000]))) is None  # a smoke run


def test_as_of_cuts_a_result_at_a_kept_evaluation():
    from ddpg.book.measures import as_of, late_evaluations

    result = _over_budget("baseline", [9, 5, 8]).result
    assert late_evaluations(result).tolist() == [2, 3, 4]  # from half the budget on
    total = result.experiment.run.total_steps
    assert book.late_balanced_counts(result) == [(total // 2, 9), (3 * total // 4, 5), (total, 8)]
    then = as_of(result, 3)
    assert then.eval_steps.tolist() == result.eval_steps[:4].tolist()
    assert then.test_returns.shape == (10, 4, 2) and then.test_trajectories.shape[1] == 4
    assert book.final_outcomes(then)["balances"].sum() == 5
    assert book.final_outcomes(as_of(result, -1))["balances"].sum() == 8


def test_the_later_half_check_applies_the_rule_at_each_late_evaluation():
    from ddpg.book import claims

    # 9, 5 and 8 of 10 trials balance at half, three quarters and all of the budget: the
    # reference's claim (at least 80%) holds at the end and at half, not at three quarters.
    shown = {"baseline": _over_budget("baseline", [9, 5, 8])}
    assert claims.later_half_holds(claims.CLAIMS[0], shown) == (2, 3)
    (row,) = [r for r in book.reproduction_rows({**_all("full"), **shown})
              if r["claim of the thesis"].startswith("The reference")]
    assert row["verdict"] == "reproduced" and row["rule holds in the later half"] == (
        "at 2 of 3 evaluations")
    # A claim on two experiments pairs their evaluations from the ends: the variant is
    # worse than the reference's lower quartile only where its return is below it.
    variant = _over_budget("no_target_network", [0, 0, 0])
    variant.result.metrics["test_returns"][:, 3] = -300.0
    claim = next(c for c in claims.CLAIMS if c.experiments == ("no_target_network", "baseline"))
    assert claims.later_half_holds(claim, {**shown, "no_target_network": variant}) == (1, 3)


def test_a_verdict_is_named_as_reversed_only_where_half_or_more_late_evaluations_disagree():
    from ddpg.book import claims

    def reversed_figures(counts):
        shown = {**_all("full"), "baseline": _over_budget("baseline", counts)}
        return [(c.figure, held, late) for c, held, late in claims.reversed_later(shown)]

    # Reproduced at the end (8 of 10), and at 1 of 3 late evaluations: most would reverse it.
    assert ("5.2", 1, 3) in reversed_figures([5, 5, 8])
    # Reproduced at 2 of 3: the later half backs it.
    assert "5.2" not in [f for f, _, _ in reversed_figures([9, 5, 8])]
    # Not reproduced at the end (5 of 10), and the rule holds at 2 of 3: reversed again.
    assert ("5.2", 2, 3) in reversed_figures([9, 9, 5])
    # A tie, 2 of 4 late evaluations each way, backs neither verdict: it is named too.
    shown = {**_all("full"), "baseline": _over_budget("baseline", [5, 9, 5, 9], early=3)}
    assert ("5.2", 2, 4) in [(c.figure, h, n) for c, h, n in claims.reversed_later(shown)]
    shown["baseline"] = _over_budget("baseline", [9, 5, 9, 9], early=3)  # 3 of 4 back it
    assert "5.2" not in [c.figure for c, _, _ in claims.reversed_later(shown)]
    # The glance table flags such a verdict in its cell rather than stating it plainly.
    fragile = {**_all("full"), "baseline": _over_budget("baseline", [5, 5, 8])}
    (row,) = [r for r in glance.rows(fragile) if r.figure == "5.2"]
    assert row.verdicts[1] == "reproduced" and row.fragile[1] == (1, 3)  # the verdict is plain
    assert glance.short_verdict(row.verdicts[1], row.fragile[1]) == (
        "reproduced (but its rule holds at only 1 of 3 later-half evaluations)", "verdict-yes")
    assert glance.short_verdict("reproduced (provisional: k = 4 (50k) has 2 of 10 trials)",
                                (2, 6))[0] == ("reproduced (k = 4 (50k) has 2 of 10 trials so "
                                               "far; but its rule holds at only 2 of 6 later-half "
                                               "evaluations)")
    steady = {**_all("full"), "baseline": _over_budget("baseline", [9, 5, 8])}
    (row,) = [r for r in glance.rows(steady) if r.figure == "5.2"]
    assert row.fragile[1] is None
    # On the twins (the remedied agent's runs), each claim is decided on its twins alone,
    # and a claim with an experiment that has no twin is not checked.
    shown = {**_all("full"), "baseline": _over_budget("baseline", [9, 5, 8]),
             "baseline_twin": _over_budget("baseline", [5, 5, 8])}
    on_twins = claims.reversed_later(shown, {"baseline": "baseline_twin"})
    assert [(c.figure, held, late) for c, held, late in on_twins] == [("5.2", 1, 3)]
    assert "5.2" not in [c.figure for c, _, _ in claims.reversed_later(shown)]


def test_a_sparse_run_finds_the_band_when_the_stated_share_of_its_trials_enters_it():
    from ddpg.book.measures import BAND_FOUND, finds_band

    at_least = int(np.ceil(BAND_FOUND * 10))  # the fewest of 10 trials that find it
    assert finds_band(_shown("sparse_k1_warmup10k", "full", at_least, 0.0).result)
    assert not finds_band(_shown("sparse_k1_warmup10k", "full", at_least - 1, 0.0).result)


def test_book_profile_names_the_setting(monkeypatch):
    monkeypatch.setenv(book.PROFILE_ENV, "fulll")
    with pytest.raises(ValueError, match=book.PROFILE_ENV):
        book.book_profile()
    monkeypatch.setenv(book.PROFILE_ENV, "smoke")
    assert book.book_profile() == "smoke"


def test_claims_are_data_whose_rules_state_their_own_thresholds():
    from ddpg.book import claims

    registry = load_registry()
    for claim in claims.CLAIMS:
        for name in claim.experiments:
            registry.resolve(name, "full")  # every experiment a claim rests on is declared
    first = claims.CLAIMS[0]
    assert f"{claims.CONSISTENT:.0%}" in first.rule
    assert f"{claims.SWINGS:.0%}" in claims.CLAIMS[1].rule and f"{claims.FAILS:.0%}" in claims.CLAIMS[1].rule
    names = book.claim_experiments()
    assert names[0] == "baseline" and len(names) == len(set(names))
    assert set(names) == {n for c in claims.CLAIMS for n in c.experiments}


def test_a_verdict_on_partial_results_is_provisional_and_says_how_many_trials():
    shown = _all("full")
    part = _shown("baseline", "full", 5, 400.0, trials=5)
    part.result.manifest["trials"] = [0, 1, 2, 3, 4]
    shown["baseline"] = part
    rows = book.reproduction_rows(shown)
    assert rows[0]["verdict"] == "reproduced (provisional: 5 of 10 trials)"
    assert "5 of 10 trials" in part.note and "provisional" in part.note
    assert not any("provisional" in r["verdict"] for r in rows if "baseline" not in r["rule"]
                   and r["claim of the thesis"].startswith(("Raising", "A longer")))


def test_a_caption_note_pasted_as_markdown_bolds_only_its_head():
    """The note's head (profile and trial count) stands out; its explanation, which names
    a command with underscores and dashes, reads as typed and is not bold."""
    import html

    from markdown_it import MarkdownIt

    from ddpg.book import tables as report

    part = _shown("no_replay", "full", 0, 75.0, trials=5)
    part.result.manifest["trials"] = [0, 1, 2, 3, 4]
    head, rest = part.note_parts
    assert head + rest == part.note and head.endswith("5 of 10 trials of 1,000,000 steps")
    assert "run no_replay --profile full" in rest and "provisional" in rest
    rendered = MarkdownIt("commonmark").renderInline(report.prose_with_head(head, rest).data)
    bold = f"<strong>{html.escape(head, quote=False)}</strong>"
    assert rendered.startswith(bold) and rendered.count("<") == 2  # one element: the head
    assert html.unescape(rendered.removeprefix(bold)) == rest


def test_a_figure_of_several_experiments_names_each_with_its_own_note():
    from markdown_it import MarkdownIt

    from ddpg.book import tables as report

    whole = _shown("batch_norm_canonical", "full", 0, 75.0)
    part = _shown("batch_norm_ddpg_paper", "full", 0, 75.0, trials=8)
    part.result.manifest["trials"] = list(range(8))
    md = report.labelled_notes([(s.result.experiment.name, *s.note_parts) for s in (whole, part)])
    rendered = MarkdownIt("commonmark").renderInline(md.data)
    assert rendered == ("batch_norm_canonical: <strong>Profile 'full': 10 trials of 1,000,000 "
                        "steps</strong>. batch_norm_ddpg_paper: <strong>Profile 'full': 8 of 10 "
                        "trials of 1,000,000 steps</strong> (partial: the verdict is provisional; "
                        "python -m ddpg run batch_norm_ddpg_paper --profile full adds the rest).")
    md = report.labelled_notes([("the thesis's networks", "Head", "."), ("dm_control's reward", "Head", ".")])
    assert md.data.startswith("The thesis's networks: ") and " dm\\_control's reward: " in md.data
    with pytest.raises(ValueError, match="notes"):
        report.labelled_notes([])


def test_the_verdict_tally_counts_a_provisional_verdict_with_its_side_and_apart():
    rows = [{"verdict": v} for v in ("reproduced", "reproduced (provisional: 8 of 10 trials)",
                                     "not reproduced", "not tested (smoke profile)",
                                     "not tested (smoke profile)")]
    assert book.verdict_tally(rows) == (
        "Of the 5 verdicts, 2 reproduce the thesis and 1 does not; 2 are not tested. One verdict "
        "rests on part of its trials, and the table marks it provisional.")
    rows[2]["verdict"] = "not reproduced (provisional: 3 of 10 trials)"
    assert book.verdict_tally(rows).endswith(
        "1 does not; 2 are not tested. Of these verdicts, 2 rest on part of their "
        "trials, and the table marks them provisional.")
    assert book.verdict_tally(rows[3:]) == (
        "Of the 2 verdicts, 0 reproduce the thesis and 0 do not; 2 are not tested. None of "
        "these verdicts is provisional.")
    # With the remedied rows apart, each setting gets its count; the provisional ones of both.
    assert book.verdict_tally(rows[:3], rows[3:]) == (
        "On the chosen setting, of the 3 verdicts, 2 reproduce the thesis and 1 does not. With "
        "both remedies, of the 2 verdicts, 0 reproduce the thesis and 0 do not; 2 are not "
        "tested. Of these verdicts, 2 rest on part of their trials, and the table marks them "
        "provisional.")


def test_every_claim_that_differs_is_discussed_and_the_untested_are_named():
    shown = _all("full", baseline=9, batch_norm_canonical=0, batch_norm_ddpg_paper=1)
    rows = book.reproduction_rows(shown)
    text = book.differing_verdicts(rows)
    differ = [(claim, row) for claim, row in zip(book.CLAIMS, rows)
              if row["verdict"].startswith("not reproduced")]
    assert differ  # batch norm, no target networks, ... (see the verdict test above)
    for claim, row in differ:
        assert claim.if_not and f"- **{claim.text}**: {row['verdict']} ({row['measured']}). " \
            f"{claim.if_not}" in text
    reproduced = [c for c, r in zip(book.CLAIMS, rows) if r["verdict"] == "reproduced"]
    assert reproduced and not any(f"**{c.text}**" in text for c in reproduced)
    assert "Not tested yet" not in text
    # On smoke results nothing is discussed and every claim is named as not tested.
    smoke = book.differing_verdicts(book.reproduction_rows(_all("smoke")))
    assert smoke.startswith("No claim tested on full-profile results so far differs")
    assert f"Not tested yet ({len(book.CLAIMS)} of {len(book.CLAIMS)}): " in smoke
    with pytest.raises(ValueError, match="rows: expected one per claim"):
        book.differing_verdicts(rows[:1])


def test_every_claim_says_what_may_explain_a_verdict_against_it():
    """Each claim has its hypothesis, and whatever it names by identifier (an experiment,
    a bridge point's change) is declared, and every chapter it sends the reader to ("the
    fidelity chapter") is in the book: a renamed point or chapter must not leave a dangling
    reference."""
    import re
    from pathlib import Path

    registry = load_registry()
    known = set(registry.names) | {"dm_control"} | {
        p.change for points in registry.bridges.values() for p in points if p.change}
    toc = (Path(__file__).parents[2] / "book" / "_toc.yml").read_text()
    chapters = set(re.findall(r"(?:file|root): (\w+)", toc))
    appendices = {}
    for name in chapters:
        title = (Path(__file__).parents[2] / "book" / f"{name}.md").read_text()
        found = re.search(r"^# Appendix ([A-Z]):", title, re.M)
        if found:
            appendices[found.group(1)] = name
    sent_to = 0
    for claim in book.CLAIMS:
        assert len(claim.if_not) > 80, claim.text
        named = set(re.findall(r"[A-Za-z0-9.\-]*_[A-Za-z0-9_.\-]*[A-Za-z0-9]", claim.if_not))
        assert named <= known, (claim.text, named - known)
        cited = set(re.findall(r"the (\w+) chapter", claim.if_not))
        assert cited <= chapters, (claim.text, cited - chapters)
        sent_to += len(cited)
        # "appendix B", "appendices A and B": each letter is an appendix page's title.
        for letters in re.findall(r"appendi(?:x|ces) ([A-Z](?: and [A-Z])*)", claim.if_not):
            for letter in letters.split(" and "):
                assert letter in appendices, (claim.text, letter, appendices)
                sent_to += 1
    assert sent_to and {"fidelity", "evaluation"} <= chapters


def test_a_return_is_written_in_whole_units_and_never_as_minus_zero():
    assert [book.whole(x) for x in (-0.4, -0.0, np.float32(-0.3), -25.9, 854.2)] == [
        "0", "0", "0", "-26", "854"]


def test_a_difference_of_returns_carries_its_sign_unless_it_rounds_to_nothing():
    from ddpg.book.tables import signed_whole
    assert [signed_whole(x) for x in (452.3, -11.6, 0.4, -0.4, np.float32(-0.0))] == [
        "+452", "-12", "0", "0", "0"]


def test_the_outcome_sentence_reads_the_last_episode_and_the_later_half():
    shown = _shown("baseline", "full", 3, 250.0)  # 3 evaluations of a 1M budget: one is late
    text = book.outcome_sentence(shown)
    assert text.startswith("With the reference, ")
    assert ", 3 of 10 trials held the pole through the last quarter of their last test " \
           "episode (median final return 250); over the later half of training they held " \
           "it in a median 0% of their stored test episodes (0% to 100%). Profile 'full': " in text


def test_the_action_change_is_the_mean_step_to_step_change_of_the_first_episode():
    shown = _shown("baseline", "full", 0, 0.0, trials=2)
    trajectories = shown.result.test_trajectories
    trajectories[0, -1, :, 0] = np.where(np.arange(STEPS) % 2, 1.0, -1.0)  # rail to rail
    trajectories[1, -1, :, 0] = np.linspace(0, 0.99, STEPS)                 # a slow ramp
    np.testing.assert_allclose(book.action_change(shown.result), [2.0, 0.01], atol=1e-6)
    np.testing.assert_allclose(book.action_change(shown.result, 0), [0.0, 0.0])


def test_a_pinned_episode_is_at_full_force_one_way_for_at_least_the_pinned_share_of_it():
    shown = _shown("baseline", "full", 0, 0.0, trials=4)
    trajectories = shown.result.test_trajectories
    cut = int(np.ceil(book.PINNED * STEPS))                 # the fewest full-force steps that pin
    step = np.arange(STEPS)
    trajectories[0, -1, :, 0] = -1.0                        # against one rail throughout
    trajectories[1, -1, :, 0] = np.where(step < cut, 1.0, 0.0)
    trajectories[2, -1, :, 0] = np.where(step < cut - 1, 1.0, book.FULL_FORCE - 1e-3)
    trajectories[3, -1, :, 0] = np.where(step % 2, 1.0, -1.0)  # full force, rail to rail
    np.testing.assert_allclose(book.full_force_share(shown.result),
                               [1.0, cut / STEPS, (cut - 1) / STEPS, 0.5])
    assert book.pinned(shown.result).tolist() == [True, True, False, False]
    assert not book.pinned(shown.result, 0).any()  # the stored first evaluation is untouched


def test_a_constant_push_pays_the_action_cost_every_step_and_never_the_goal():
    from ddpg.book.measures import constant_push_returns
    from tasks.config import TaskConfig

    # The sparse reward pays k only in the band |s1| < 0.01, which a push against a rail
    # never reaches from the hanging start; its cost is 0.03 a^2 at every step.
    task = TaskConfig(reward="sparse", episode_length=200)
    np.testing.assert_allclose(constant_push_returns(task, starts=2), -0.03 * 200, rtol=1e-5)
    # dm_control's reward pays nothing while the pole hangs still, so a push that swings it
    # a little scores above zero, and far below the 1,000 of balancing throughout.
    pushed = constant_push_returns(TaskConfig(reward="swingup"), starts=2)
    assert pushed.shape == (2, 2) and np.all((pushed > 0) & (pushed < 200))


def test_the_runs_within_the_push_range_are_those_whose_rounded_median_lies_in_it():
    from ddpg.book.measures import within_push_range

    push = np.array([[74.1, 75.4], [76.3, 74.9]])  # rounded outward: 74 to 77
    named = [(f"median {r}", _shown("baseline", "full", 0, r).result)
             for r in (73.4, 73.6, 75.0, 77.4, 77.6, 400.0)]
    assert within_push_range(push, named) == ["median 73.6", "median 75.0", "median 77.4"]


def test_every_claim_that_compares_runs_names_each_runs_pinned_count():
    from ddpg.book.claims import CLAIMS, pinned_counts

    shown = _all("full")
    for claim in CLAIMS:
        counts = pinned_counts(claim, shown).split("; ")
        assert len(counts) == len(claim.experiments), claim.text
        if len(claim.experiments) > 1:
            assert [c.split(": ")[0] for c in counts] == list(claim.labels), claim.text
        else:
            assert counts == ["0/10"], claim.text


def test_pinned_over_training_counts_each_kept_evaluation_and_whether_it_stays_pinned():
    shown = _shown("baseline", "full", 0, 0.0, trials=3)    # kept at steps 0, 10 and 20
    actions = shown.result.test_trajectories[..., 0]
    actions[0] = [[0.0] * STEPS, [1.0] * STEPS, [1.0] * STEPS]    # pinned, then stays
    actions[1] = [[-1.0] * STEPS, [0.0] * STEPS, [-1.0] * STEPS]  # pinned, comes back, again
    actions[2] = [[0.0] * STEPS] * 3                              # never
    assert book.pinned_over_training(shown.result).tolist() == [
        [False, True, True], [True, False, True], [False, False, False]]
    # Episodes pinned with a next evaluation: trial 0 at 10 (stays), trial 1 at 0 (does not);
    # the last evaluation has no next, so trial 1's pin there is not counted.
    assert book.stays_pinned(shown.result) == (1, 2)


def test_the_pinned_sentence_names_the_end_the_whole_of_training_and_what_followed_a_pin():
    shown = _shown("baseline", "full", 0, 0.0, trials=3)    # kept at steps 0, 10 and 20
    actions = shown.result.test_trajectories[..., 0]
    actions[:] = 0.0
    assert book.pinned_sentence(shown.result) == (
        "none of the 3 trials was pinned at full force one way at any stored evaluation")
    actions[0, -1] = 1.0                                    # pinned only at the last evaluation
    assert book.pinned_sentence(shown.result) == (
        "1 of 3 trials ended with the actor pinned at full force one way and 1 was pinned at "
        "some stored evaluation; no test episode with a later evaluation was pinned")
    actions[1, :2] = -1.0                                   # pinned at 0 and 10, free at 20
    assert book.pinned_sentence(shown.result) == (
        "1 of 3 trials ended with the actor pinned at full force one way and 2 were pinned at "
        "some stored evaluation; 1 of the 2 pinned test episodes that had a later evaluation "
        "(50%) were followed by a pinned one")


def test_the_stays_pinned_phrase_takes_counts_summed_over_results():
    assert book.stays_pinned_phrase(*np.sum([(2, 3), (1, 1)], axis=0)) == (
        "3 of the 4 pinned test episodes that had a later evaluation (75%) were followed by "
        "a pinned one")
    assert book.stays_pinned_phrase(0, 0) == "no test episode with a later evaluation was pinned"


def test_the_pinned_threshold_rows_count_the_trials_at_each_bound():
    shown = _shown("baseline", "full", 0, 0.0, trials=3)
    actions = shown.result.test_trajectories[..., 0]
    actions[:] = 0.0
    actions[0, -1] = 1.0     # pinned at any bound
    actions[1, -1] = 0.985   # stuck at the rail, but below 0.99
    actions[2, -1] = -0.96   # pinned only from 0.95
    other = _shown("no_replay", "full", 0, 0.0, trials=2)
    other.result.test_trajectories[..., 0] = 0.0
    rows = book.pinned_threshold_rows({"baseline": shown.result, "no_replay": other.result})
    assert rows == [
        {"run": "baseline", "pinned from |a| ≥ 0.99": "1/3", "pinned from |a| ≥ 0.98": "2/3",
         "pinned from |a| ≥ 0.95": "3/3"},
        {"run": "no_replay", "pinned from |a| ≥ 0.99": "0/2", "pinned from |a| ≥ 0.98": "0/2",
         "pinned from |a| ≥ 0.95": "0/2"}]


def test_the_stays_pinned_cases_never_read_zero_of_zero():
    assert book.stays_pinned_cases(42, 45) == "42 of 45 cases"
    assert book.stays_pinned_cases(0, 3) == "0 of 3 cases"
    assert book.stays_pinned_cases(0, 0) == (
        "no case (no test episode with a later evaluation was pinned)")


def test_the_pinned_figure_draws_each_result_as_a_share_of_its_own_trials():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ten, two = _shown("baseline", "full", 0, 0.0), _shown("no_replay", "full", 0, 0.0, trials=2)
    ten.result.test_trajectories[:5, -1, :, 0] = 1.0   # 5 of 10 pinned at the last evaluation
    two.result.test_trajectories[:1, 1:, :, 0] = -1.0  # 1 of 2 from the second on
    fig = book.pinned_figure([("ten", ten), ("two", two)])
    lines = fig.axes[0].get_lines()
    assert [line.get_label() for line in lines] == ["ten (10 trials)", "two (2 trials)"]
    np.testing.assert_allclose(lines[0].get_ydata(), [0, 0, 0.5])
    np.testing.assert_allclose(lines[1].get_ydata(), [0, 0.5, 0.5])
    np.testing.assert_allclose(lines[1].get_xdata(), [0, 10, 20])
    plt.close(fig)


def test_the_sparse_figure_draws_the_band_steps_each_rule_compares():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    thesis = _shown("sparse_k4_warmup10k", "full", 0, -30.0, initial_return=0.0)
    remedied = _shown("sparse_k4_warmup10k_freed", "full", 0, 100.0, initial_return=0.0)
    # In the band (|s1 / pi| < 0.00318) for 30 steps of 6 remedied trials, from the second
    # evaluation on; the rest, and the thesis's networks, hang.
    remedied.result.test_trajectories[:6, 1:, -30:, 2] = 0.003
    np.testing.assert_array_equal(book.measures.band_steps_over_training(remedied.result)[:, -1],
                                  book.upright_band_steps(remedied.result))
    fig = book.plots.families_figure("Fig.", [("thesis", thesis), ("remedied", remedied)],
                                     band=True)
    returns, band = fig.axes
    assert band.get_ylabel() == "steps in the upright band"
    medians = [line.get_ydata() for line in band.get_lines()]
    np.testing.assert_allclose(medians[0], [0, 0, 0])
    np.testing.assert_allclose(medians[1], [0, 30, 30])  # 6 of 10 at 30: the median is 30
    plt.close(fig)
    assert len(book.plots.families_figure("Fig.", [("thesis", thesis)]).axes) == 1


def test_the_book_check_names_a_table_pandas_cut_short_and_the_chapters_fix_passes(tmp_path):
    """pandas shows a long cell or a long table cut short unless a chapter says otherwise;
    the book's check must name both, and a table shown after show_tables_whole passes."""
    import sys
    from pathlib import Path

    import pandas as pd

    from ddpg.book import tables as report

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
    from check_book import problems

    (tmp_path / "_static" / "mathjax").mkdir(parents=True)
    (tmp_path / "_static" / "mathjax" / "tex-chtml.js").write_text("")
    sentence = "ddpg.py:54-55: noise_var.assign_sub(ou_theta * noise_var - N(0, sigma))"
    table = pd.DataFrame({"evidence": [sentence] * 100})

    def check(html):
        (tmp_path / "page.html").write_text(f"<html><body>{html}</body></html>")
        return problems(tmp_path, smoke=False)

    with pd.option_context("display.max_colwidth", 50, "display.max_rows", 60,
                           "display.max_columns", 20):  # pandas' defaults, restored after
        found = check(table._repr_html_())
        assert any("a cell cut at 'ddpg.py:54-55: noise_var" in p for p in found), found
        assert any("rows or columns hidden" in p for p in found), found
        report.show_tables_whole()
        whole = table._repr_html_()
        assert whole.count(sentence) == 100 and check(whole) == []


def test_the_book_check_names_each_glued_value_the_build_log_says_is_missing():
    """A page whose cell lost its outputs still builds, with gaps where the values were;
    only the build's log says so, in the colours of a terminal."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
    from check_book import log_problems

    log = ("\x1b[91m/repo/book/evaluation.md:140: WARNING: No key 'warmup_sb3_defaults' found "
           "in glue data for this document. (use `path::key`, to glue from another document) "
           "[mystnb.glue]\x1b[39;49;00m\n"
           "/repo/book/evaluation.md:21: WARNING: unknown document: 'summary'\n")
    assert log_problems(log) == [
        "evaluation.md:140: the computed value 'warmup_sb3_defaults' is missing from the page "
        "(its cell's output was lost or never glued)"]
    assert log_problems("build succeeded.\n") == []


def test_the_books_build_gives_the_notebook_client_time_for_every_output(monkeypatch):
    """The chapters run through jupyter-cache's single_nb_execution (myst-nb's cache and
    force modes); the book's extension makes it hand the notebook client a long wait for a
    cell's outputs and an error, not silence, where they do not come."""
    import nbformat
    from jupyter_cache.executors import utils
    from myst_nb.core.execute import cache, direct

    from ddpg.book import build as book_build

    for module in (cache, direct):  # restored after the test
        monkeypatch.setattr(module, "single_nb_execution", module.single_nb_execution)
    passed = {}
    monkeypatch.setattr(utils, "executenb", lambda nb, **kwargs: passed.update(kwargs))
    # An app that takes the extension's node and transform (tests/book/test_build_extension.py
    # builds a page with them) and does nothing with them.
    import types
    app = types.SimpleNamespace(add_enumerable_node=lambda *args, **kwargs: None,
                                add_transform=lambda transform: None)
    book_build.setup(app)
    book_build.setup(app)  # a second app in one process: still one wrapper
    for module in (cache, direct):
        passed.clear()
        module.single_nb_execution(nbformat.v4.new_notebook(), cwd=None, timeout=60,
                                   allow_errors=False)
        assert passed["iopub_timeout"] == 120 and passed["raise_on_iopub_timeout"] is True
        assert passed["timeout"] == 60
    assert module.single_nb_execution.__wrapped__ is utils.single_nb_execution


def test_a_computed_sentence_pasted_as_markdown_reads_as_its_own_text():
    """report.prose escapes what Markdown would read as markup, so a finding that names
    pilot_thesis_reward_0.05s_no_critic_l2 or a <b> or $x$ shows those characters."""
    import html

    from markdown_it import MarkdownIt

    from ddpg.book import tables as report

    sentence = ("With pilot_thesis_reward_0.05s_no_critic_l2, -67 over 3 x 5,000 *episodes* "
                "[a](b) <b>x</b> $x$ `c` _d_ a & b; c | d ~~e~~ f\\g # h")
    rendered = MarkdownIt("commonmark").renderInline(report.prose(sentence).data)
    assert "<" not in rendered  # no element: every tag was escaped
    assert html.unescape(rendered) == sentence


def test_final_returns_are_compared_without_the_shift():
    # reward_shift's final 0 includes its shift of -0.5 on each of 1000 steps: 500 on the
    # baseline's scale, above every one of the baseline's 400s.
    shown = _all("full", reward_shift=3)
    c = book.compare_final_returns(shown["reward_shift"].result, shown["baseline"].result)
    assert c.variant.tolist() == [500.0] * 10 and c.reference.tolist() == [400.0] * 10
    assert c.p == pytest.approx(2 / 184_756)
    assert c.medians_text() == f"median 500 vs 400 (rank-sum p = {2 / 184_756:.2g}, 10 vs 10 trials)"
    # Unshifted rewards compare as they are: the same returns, no difference at all.
    same = book.compare_final_returns(shown["no_replay"].result, shown["baseline"].result)
    assert same.p == 1.0 and same.test_text() == "rank-sum p = 1, 10 vs 10 trials"


def test_results_of_different_profiles_are_never_compared():
    variant = _shown("noise_sb3_reading", "full", 2, 100.0, trials=6)
    reference = _shown("baseline", "full", 9, 400.0)
    # A result of another profile (a smoke run standing in) is not compared at all.
    smoke = _shown("noise_sb3_reading", "smoke", 0, 0.0, trials=2)
    assert book.comparable(smoke, reference) is None
    assert book.comparable(variant, reference).p == book.compare_final_returns(
        variant.result, reference.result).p


def test_a_table_with_a_named_index_has_one_header_row():
    import pandas as pd

    from ddpg.book.tables import one_header_row

    frame = pd.DataFrame({"setting": ["a", "b"], "trials": ["1 of 2", "2 of 2"]}).set_index("setting")
    html = one_header_row(frame)
    assert html.count("<tr") == 3  # one header row, two body rows
    assert "<th>setting</th>" in html and "<td>a</td>" in html
    plain = pd.DataFrame({"trials": [1, 2]})  # no named index: pandas' own, unchanged
    assert one_header_row(plain) == plain._repr_html_()


def test_counts_read_as_a_sentence_says_them():
    from ddpg.book.tables import agree, counted, k_of_n, of_trials, shown_difference

    assert [k_of_n(10, 10), k_of_n(0, 10), k_of_n(4, 10), k_of_n(1, 1)] == [
        "all 10 of its", "none of its 10", "4 of its 10", "1 of its 1"]
    assert [counted(1, "trial"), counted(3, "trial"), counted(2, "child", "children")] == [
        "1 trial", "3 trials", "2 children"]
    assert agree(1, "holds", "hold") == "holds" and agree(0, "holds", "hold") == "hold"
    assert of_trials([True, False, True]) == "2 of 3"
    assert of_trials([True, False, True], between="/") == "2/3"  # a table cell
    assert shown_difference(569.6, 153.4) == 417  # 570 - 153, as printed; not 416.2


def test_a_column_without_runs_of_its_own_is_never_flagged_for_the_chosen_settings_runs():
    # 5.9 is fragile on the chosen setting (its rule holds at 1 of 3 late evaluations). No
    # literal run is declared for it, so that column shows a dash and has no flag.
    shown = {**_all("full"),
             "sparse_k4_warmup100k": _over_budget("sparse_k4_warmup100k", [5, 5, 8])}
    (row,) = [r for r in glance.rows(shown) if r.figure == "5.9"]
    assert row.fragile[1] == (1, 3)
    assert row.verdicts[0] == "" and row.fragile[0] is None
