"""The future-work chapter's computations, on hand-built results: the claims' rows follow
`claims.decide` and say which run is missing; the glance table gains their rows without
counting them among the thesis's claims; the shared layer's parameters are counted once."""
import re

import numpy as np
from test_book import _shown
from test_glance import _everything

from ddpg.book import claims, glance
from ddpg.book.future_work import chapter
from ddpg.book.future_work.claims import FUTURE_CLAIMS, as_hope, future_claim_experiments


def _future(balanced=10):
    shown = _everything()
    for name in future_claim_experiments():
        shown.setdefault(name, _shown(name, "full", balanced, 400.0 if balanced >= 8 else 0.0))
    return shown


def test_each_claims_row_is_its_decided_verdict_a_missing_run_is_not_run_and_a_smoke_one_unmeasured():
    shown = _future()
    rows = chapter.claim_rows(shown)
    assert [r["the hope"] for r in rows] == [c.text for c in FUTURE_CLAIMS]
    for row, claim in zip(rows, FUTURE_CLAIMS):
        verdict, measured = claims.decide(claim, shown)
        # A hope says whether its rule holds: the thesis never tested it to be reproduced.
        assert (row["verdict"], row["measured"]) == (as_hope(verdict), measured)
        assert row["verdict"].startswith(("holds", "does not hold"))
        assert row["rule"] == claim.rule
    del shown["prioritized_replay"]
    row = chapter.claim_rows(shown)[[c.experiments[0] for c in FUTURE_CLAIMS].index(
        "prioritized_replay")]
    assert row == {"the hope": "Prioritized replay learns sooner than the reference",
                   "rule": row["rule"], "measured": "no full-length result yet",
                   "verdict": "not run", "rule holds in the later half": ""}
    # A smoke run standing in: not run, as the summary says, and no p-value of a few
    # thousand steps shown.
    shown["prioritized_replay"] = _shown("prioritized_replay", "smoke", 0, 0.0)
    row = chapter.claim_rows(shown)[[c.experiments[0] for c in FUTURE_CLAIMS].index(
        "prioritized_replay")]
    assert row["verdict"] == "not run"
    assert row["measured"] == chapter.SMOKE_ONLY
    # Each section decides the claims that point at its figure, and every claim has one.
    sectioned = [c for label in chapter.SECTIONS for c in chapter.section_claims(label)]
    assert sorted(c.text for c in sectioned) == sorted(c.text for c in FUTURE_CLAIMS)
    assert chapter.verdict_sentence(FUTURE_CLAIMS[0], _future()).startswith(
        FUTURE_CLAIMS[0].text + ": ")


def test_a_verdict_that_fails_gives_its_hypothesis_and_one_that_holds_does_not():
    (shared,) = chapter.section_claims("fig-shared")[:1]
    assert all(c.if_not for c in FUTURE_CLAIMS)  # every hope says what may stop it
    held = _future()
    assert claims.decide(shared, held)[0] == "reproduced"
    assert "hypothesis" not in chapter.verdict_sentence(shared, held)
    failed = _future()
    failed["shared_phi"] = _shown("shared_phi", "full", 0, -300.0)  # far below the reference
    text = chapter.verdict_sentence(shared, failed)
    assert text.startswith(shared.text + ": does not hold. The rule gives median -300 vs ")
    assert text.endswith(f" Why it may not hold, a hypothesis: {shared.if_not}")


def test_the_glance_table_shows_the_hopes_apart_from_the_thesiss_claims():
    found = glance.rows(_future())
    future = [r for r in found if r.future]
    assert [r.finding for r in future] == [c.text for c in FUTURE_CLAIMS]
    for row in future:
        assert 0 < len(row.reason.split()) <= glance.REASON_WORDS, row.reason
        # The rank-sum test's p-value, without its trial counts (the chapter gives those).
        assert re.search(r"\(rank-sum p = [0-9.e-]+\)", row.reason), row.reason
        assert " trials)" not in row.reason, row.reason
    held = sum(r.verdicts[1] == "reproduced" for r in found if r.figure and not r.future)
    assert glance.tally(found) == (f"On the chosen setting, {held} of the thesis's 9 claims "
                                   f"reproduce{'s' if held == 1 else ''}, {9 - held} "
                                   f"{'does' if 9 - held == 1 else 'do'} not.")
    html = glance.table_html(found)
    assert 'href="future_work.html#fig-normalization">future §5.2</a>' in html
    assert "future" not in glance.which(found)
    # A hope whose runs are not all shown has no row.
    shown = _future()
    del shown["baseline_freed"]
    assert len([r for r in glance.rows(shown) if r.future]) == len(FUTURE_CLAIMS) - 1


def test_the_shared_layer_is_counted_once_and_the_heads_in_the_critic():
    shown = _future()
    reference = chapter.parameters(shown["baseline"])
    shared = chapter.parameters(shown["shared_phi"])
    heads = chapter.parameters(shown["shared_phi_model_value"])
    state_size, first = 4, 400
    assert reference.shared == 0 and shared.shared == heads.shared == state_size * first + first
    # The reference's two first layers become one.
    assert shared.total == reference.total - shared.shared
    assert shared.actor == reference.actor - shared.shared
    assert heads.critic > shared.critic and heads.actor == shared.actor
    rows = chapter.parameter_rows([("ref", shown["baseline"]), ("shared", shown["shared_phi"])])
    assert rows[0]["beside the reference"] == "+0.0%" and rows[1]["shared layer"] == "2,000"
    assert rows[1]["beside the reference"] == f"{-shared.shared / reference.total:+.1%}"


def test_the_speed_rows_read_the_newest_variants_record():
    rows, device = chapter.speed_rows([("ref", "baseline"), ("wn", "weight_norm"),
                                       ("none", "not_a_run")])
    assert [r["run"] for r in rows] == ["ref", "wn"] and rows[0]["beside the reference"] == "1.00x"
    assert device and np.isfinite(float(rows[1]["beside the reference"].rstrip("x")))


def test_a_hope_that_half_or_more_of_the_later_half_reverses_is_counted_and_flagged():
    from test_book import _over_budget

    # The shared layer's median final return reaches the reference's lower quartile (400)
    # at the last evaluation only: at half and three quarters of the budget it is -300.
    shown = _future()
    shown["baseline"] = _over_budget("baseline", [10, 10, 10])
    shown["shared_phi"] = _over_budget("shared_phi", [10, 10, 10])
    shown["shared_phi"].result.metrics["test_returns"][:, 2:4] = -300.0
    (shared,) = chapter.section_claims("fig-shared")[:1]
    assert chapter.outcome(shared, shown)[0] == "holds"
    assert [(c.text, held, late) for c, held, late in chapter.fragile_hopes(shown)] == [
        (shared.text, 1, 3)]
    row = chapter.claim_rows(shown)[list(FUTURE_CLAIMS).index(shared)]
    assert row["rule holds in the later half"] == "at 1 of 3 evaluations"
    (cell,) = [r for r in glance.rows(shown) if r.future and r.finding == shared.text]
    assert glance.short_verdict(cell.verdicts[1], cell.fragile[1])[0] == (
        "holds (but its rule holds at only 1 of 3 later-half evaluations)")
    assert ("Its rule holds at 1 of the 3 later-half evaluations, so the verdict rests on "
            "where training stopped.") in chapter.verdict_sentence(shared, shown)
    # Held at every late evaluation: nothing to flag.
    shown["shared_phi"] = _over_budget("shared_phi", [10, 10, 10])
    assert shared.text not in [c.text for c, _, _ in chapter.fragile_hopes(shown)]


def test_a_provisional_verdict_lists_each_partial_run_by_its_label():
    shown = _future()
    for name, stored in (("weight_norm", 4), ("baseline", 8), ("batch_norm_canonical", 6)):
        shown[name].result.manifest["trials"] = list(range(stored))
    verdict = claims.decide(FUTURE_CLAIMS[0], shown)[0]
    assert verdict.endswith("(provisional: weight normalization has 4 of 10, the reference has "
                            "8 of 10 and canonical batch norm has 6 of 10 trials)"), verdict


def test_native_scores_are_set_against_each_trials_own_final_return(monkeypatch):
    from ddpg.book.measures import trial_returns

    shown = _future()
    reference = shown["baseline"]
    final = trial_returns(reference.result)[:, -1]
    trials = list(reference.result.trials)
    # Stored scores for two trials only, listed out of order: each is matched by its trial.
    episodes = {trials[3]: np.array([final[3] + 1.0, final[3] + 3.0, final[3] + 5.0]),
                trials[0]: np.array([final[0] - 2.0] * 3)}
    monkeypatch.setattr(chapter.loading, "swingup_scores", lambda name, profile: episodes)
    assert list(chapter.native_scores(reference)) == [final[0] - 2.0, final[3] + 3.0]
    assert np.allclose(chapter.native_minus_final(reference), [-2.0, 3.0])
    assert chapter.median_gap(reference) == 2.5
    monkeypatch.setattr(chapter.loading, "swingup_scores", lambda name, profile: {})
    assert chapter.median_gap(reference) is None


def test_the_published_range_spans_the_lowest_and_highest_mean_of_the_published_rows(monkeypatch):
    # Hand-built rows, out of order, one mean with decimals: the range is read, never typed.
    monkeypatch.setattr(chapter, "PUBLISHED", (("a", "812.5 ± 9", "1M", "x"),
                                               ("b", "790 ± 40", "500k", "y"),
                                               ("c", "850 ± 3", "100k", "z")))
    assert chapter.published_range() == (790.0, 850.0)


def test_a_pair_the_suite_orders_against_its_final_returns_is_named(monkeypatch):
    # The heads' run ends higher (400 vs 300) than the shared layer without heads.
    shown = _future()
    shown["shared_phi"] = _shown("shared_phi", "full", 10, 300.0)
    heads = next(c for c in FUTURE_CLAIMS if c.experiments[:2] == ("shared_phi_model_value",
                                                                   "shared_phi"))
    suite = {"shared_phi_model_value": 250.0, "shared_phi": 280.0}  # the suite reverses them

    def scores(name, profile):
        return {0: np.array([suite.get(name, 400.0)] * 3), 1: np.array([suite.get(name, 400.0)] * 3)}

    monkeypatch.setattr(chapter.loading, "swingup_scores", scores)
    assert [(c, *v) for c, *v in chapter.native_reversals(shown)] == [
        (heads, 400.0, 300.0, 250.0, 280.0)]
    suite["shared_phi_model_value"] = 290.0  # the same order on both: nothing to say
    assert chapter.native_reversals(shown) == []
    # A smoke run in place of a full one is never compared.
    suite["shared_phi_model_value"] = 250.0
    shown["shared_phi"] = _shown("shared_phi", "smoke", 10, 300.0)
    assert heads not in [c for c, *_ in chapter.native_reversals(shown)]
