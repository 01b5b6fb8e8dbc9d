"""The findings at a glance, on hand-built results: each verdict follows its result, each
column reads its own setting, each reason stays short, and each label names the setting
its experiment ran on."""
import dataclasses

from test_book import _all, _shown

from ddpg import book
from ddpg.book import claims, glance
from tasks.config import TaskConfig

SPARSE = ["sparse_k1_warmup10k", "sparse_k4_warmup10k", "sparse_k4_warmup50k",
          "sparse_k4_warmup100k"]


def _everything(**balanced):
    """Every experiment the table reads, on the full profile, `balanced` trials of each."""
    shown = _all("full", **{n: b for n, b in balanced.items() if not n.endswith("_freed")
                            and n != "baseline_literal"})
    for name in ["baseline_literal", "dqn", "noise_sb3_reading", "sb3_defaults",
                 *(n + glance.REMEDIED for n in SPARSE)]:
        b = balanced.get(name, 10)
        shown[name] = _shown(name, "full", b, 400.0 if b >= 8 else 0.0)
    return shown


def _row(found, figure):
    (row,) = [r for r in found if r.figure == figure]
    return row


def test_a_verdict_flips_when_its_result_does():
    chosen, literal = glance.COLUMNS.index("chosen setting"), glance.COLUMNS.index(
        "Table 4.1, literally")
    held = _row(glance.rows(_everything(baseline=9, baseline_literal=0)), "5.2")
    assert held.verdicts[chosen] == "reproduced" and held.verdicts[literal] == "not reproduced"
    dropped = _row(glance.rows(_everything(baseline=2, baseline_literal=9)), "5.2")
    assert dropped.verdicts[chosen] == "not reproduced" and dropped.verdicts[literal] == "reproduced"
    # The reason carries the counts that decided it.
    assert "Thesis's text: 9/10 balance" in dropped.reason and "2/10 balance" in dropped.reason


def test_each_column_reads_its_own_setting_and_says_where_none_ran():
    remedied = glance.COLUMNS.index("with both remedies")
    shown = _everything(sparse_k4_warmup100k=0, sparse_k4_warmup100k_freed=9)
    found = glance.rows(shown)
    near_optimal = _row(found, "5.9")
    assert near_optimal.verdicts[1] == "not reproduced"
    assert near_optimal.verdicts[remedied] == "reproduced"
    # Batch normalization has no literal run and no remedied twin declared: a dash, which
    # the key reads as "not declared", not "not run", which it reads as still to come.
    assert _row(found, "5.3").verdicts[0] == _row(found, "5.3").verdicts[remedied] == ""
    assert 'title="not declared on this setting">–</td>' in glance.table_html(
        [_row(found, "5.3")])
    # A twin that is declared but not stored is "not run", and the reason leaves it out.
    del shown["sparse_k4_warmup100k_freed"]
    row = _row(glance.rows(shown), "5.9")
    assert row.verdicts[remedied] == "not run" and "remedies" not in row.reason


def test_a_partial_twin_gives_a_provisional_verdict():
    shown = _everything()
    freed = shown["sparse_k1_warmup10k_freed"]
    cut = dataclasses.replace(freed.result.experiment,
                              run=dataclasses.replace(freed.result.experiment.run,
                                                      seeds=tuple(range(20))))
    shown["sparse_k1_warmup10k_freed"] = freed._replace(
        result=dataclasses.replace(freed.result, experiment=cut))
    verdict = _row(glance.rows(shown), "5.6").verdicts[2]
    assert verdict.endswith("(provisional: 10 of 20 trials)"), verdict


def test_every_reason_is_short_and_every_row_links_its_figure():
    found = glance.rows(_everything(baseline=3, batch_norm_ddpg_paper=0))
    assert [r.figure for r in found[:9]] == [c.figure for c in claims.CLAIMS]
    assert len(found) == len(claims.CLAIMS) + len(glance.OTHERS)
    for row in found:
        assert 0 < len(row.reason.split()) <= glance.REASON_WORDS, row.reason
    html = glance.table_html(found)
    for row in found:
        page, label = row.anchor.split("#")
        assert f'href="{page}.html#{label}"' in html
    # A figure is named as one, a section by its sign: a bare "5.1" read as a missing figure.
    assert 'href="evaluation.html#fig-baseline">Fig. 5.2</a>' in html
    assert 'href="evaluation.html#fig-shift-noise">§5.1</a>' in html
    assert glance.cited("5.3") == "Fig. 5.3" and glance.cited("section 6") == "§6"
    held = sum(r.verdicts[1] == "reproduced" for r in found if r.figure)
    assert glance.tally(found) == (f"On the chosen setting, {held} of the thesis's 9 claims "
                                   f"reproduce{'s' if held == 1 else ''}, {9 - held} "
                                   f"{'does' if 9 - held == 1 else 'do'} not.")


def test_the_summary_label_names_the_setting_its_experiment_ran_on():
    shown = _all("full")
    reference = claims.CLAIMS[0]
    ran = shown["baseline"].result.experiment
    label = claims.claim_label(reference, shown)
    assert claims.setting_label(ran) in label
    # Whatever the run's reward was, the label names it, and no other.
    for reward in ("handcrafted", "swingup"):
        task = dataclasses.replace(ran.task, reward=reward, reward_params={})
        moved = shown["baseline"].result
        moved = dataclasses.replace(moved, experiment=dataclasses.replace(ran, task=task))
        label = claims.claim_label(reference, {**shown, "baseline": shown["baseline"]._replace(
            result=moved)})
        named = [r for r, text in claims.REWARD_NAMES.items() if text in label]
        assert named == [reward], (reward, label)
    # The critic's L2 as the run had it.
    with_l2 = dataclasses.replace(ran, agent=dataclasses.replace(ran.agent, critic_weight_decay=1e-2))
    assert "with the critic's L2" in claims.setting_label(with_l2)
    assert "no critic L2" in claims.setting_label(
        dataclasses.replace(ran, agent=dataclasses.replace(ran.agent, critic_weight_decay=0.0)))
    sparse = dataclasses.replace(ran, task=TaskConfig(reward="sparse", reward_params={"magnitude": 4.0}))
    assert claims.setting_label(sparse).startswith("the sparse reward (k = 4)")


def test_the_summary_rows_carry_the_label():
    rows = book.reproduction_rows(_all("full"))
    assert rows[0]["claim of the thesis"].startswith(claims.CLAIMS[0].text + " (on ")


def test_a_glance_cell_shows_the_verdicts_side_first_and_is_classed_by_it():
    assert glance.short_verdict("reproduced") == ("reproduced", "verdict-yes")
    assert glance.short_verdict("not reproduced (provisional: 2 of 10 trials)") == (
        "not reproduced (2 of 10 trials so far)", "verdict-no")
    assert glance.short_verdict("not tested (smoke profile)") == (
        "not tested (smoke profile)", "verdict-none")
    assert glance.short_verdict(glance.NOT_RUN) == ("not run", "verdict-none")
    # A fragile cell gives the summary's count, with a word of contrast for its side.
    assert glance.short_verdict("reproduced", (1, 6))[0] == (
        "reproduced (but its rule holds at only 1 of 6 later-half evaluations)")
    assert glance.short_verdict("does not hold", (5, 6))[0] == (
        "does not hold (yet its rule holds at 5 of 6 later-half evaluations)")
    html = glance.table_html(glance.rows(_everything(baseline=9, baseline_literal=0)))
    assert '<td class="verdict-no">not reproduced</td><td class="verdict-yes">reproduced</td>' \
        in html


def test_a_sections_table_sets_words_left_and_counts_right_and_escapes_its_text():
    from ddpg.book import tables

    html = tables.html_table([{"run": "a <b>", "trials": "4/10", "return": "-30", "share": "67%"}]).data
    assert "<td>a &lt;b&gt;</td>" in html
    assert html.count('<td class="num">') == 3
    import pytest

    with pytest.raises(ValueError, match="rows: expected at least one row"):
        tables.html_table([])


def test_the_summary_decides_a_sparse_claim_again_on_the_remedied_twins():
    shown = _everything(sparse_k4_warmup100k=0, sparse_k4_warmup100k_freed=9)
    rows = book.reproduction_rows(shown, glance.remedied_names())
    near_optimal = [r for r in rows if r["claim of the thesis"].startswith("With k = 4 and a 100k")]
    assert [r["verdict"] for r in near_optimal] == ["not reproduced", "reproduced"]
    assert "leaky relu critic" in near_optimal[1]["claim of the thesis"]
    assert "the saturation cost" in near_optimal[1]["claim of the thesis"]
    assert "leaky" not in near_optimal[0]["claim of the thesis"]
    # Every sparse claim twice, every other claim once.
    assert len(rows) == len(claims.CLAIMS) + 4
    assert all(r["actors pinned at a rail"] for r in rows)


def test_the_batch_norm_reason_says_which_half_of_the_rule_each_placement_fails():
    # Hand-built trials either hang all episode (no swing-up) or stay upright (both).
    found = glance.rows(_everything(batch_norm_canonical=10, batch_norm_ddpg_paper=0))
    reason = _row(found, "5.3").reason
    assert reason.startswith("Both placements must pass. Canonical balances too often (10/10 "
                             "swing up, 10/10 balance")
    assert "; the DDPG paper's swings up too rarely (0/10 swing up" in reason
    assert "passes" not in reason  # neither placement passes here


def test_a_sparse_pair_at_zero_band_steps_on_both_sides_reads_as_a_tie():
    # Hand-built trials that balance stay in the band; the others hang, outside it.
    tie = _row(glance.rows(_everything(sparse_k1_warmup10k=0, sparse_k4_warmup10k=0)), "5.7")
    assert tie.reason.startswith("Chosen setting: a tie at zero band steps (k=1 and k=4 "
                                 "both); "), tie.reason
    assert tie.verdicts[1] == "not reproduced"  # the rule still decides: no help is found
    apart = _row(glance.rows(_everything(sparse_k1_warmup10k=0, sparse_k4_warmup10k=9)), "5.7")
    assert apart.reason.startswith("Chosen setting (k=4): "), apart.reason
    assert apart.verdicts[1] == "reproduced"


def test_the_reference_reason_counts_the_remedied_twin_where_it_is_stored():
    shown = _everything(baseline=9)
    assert "Both remedies" not in _row(glance.rows(shown), "5.2").reason
    shown["baseline_freed"] = _shown("baseline_freed", "full", 4, 0.0)
    reason = _row(glance.rows(shown), "5.2").reason
    assert reason.endswith("Both remedies: 4/10 balance."), reason
    assert len(reason.split()) <= glance.REASON_WORDS
