"""The findings at a glance: one row per figure of the thesis's evaluation, then the book's
own comparisons, then the hopes of the thesis's future work, run here. Each claim is decided by its rule (`ddpg.book.claims`) on up to three
settings: the thesis's text taken literally, the chosen setting, and the chosen setting
with both remedies of the sparse reward's dead critics. Each reason is a typed sentence
template filled from the stored results; no number or verdict is typed.
"""
from __future__ import annotations

import dataclasses
import html
import re
from typing import Callable

import numpy as np

from ddpg.book.claims import (BATCH_NORM_PLACEMENTS, CLAIMS, Claim, decide, placement_miss,
                              reversed_in_later_half, with_twins)
from ddpg.book.future_work.claims import FUTURE_CLAIMS, as_hope, future_claim_experiments
from ddpg.book.tables import agree, of_trials, whole
from ddpg.book.measures import (constant_push_returns, final_outcomes,
                                late_balance_text, pinned, trial_returns, upright_band_steps)
from ddpg.book.results import EVALUATION_EXPERIMENTS, Shown, book_profile, results
from ddpg.book import reward_objective
from ddpg.experiments.loading import ExperimentNotRun, load_analysis, load_stored
from ddpg.experiments.registry import load_registry

REASON_WORDS = 25  # a reason longer than this is not read at a glance

# The thesis's text on this pole: only the reference is run so (the fidelity chapter shows
# why the chosen setting departs from it).
LITERAL = {"baseline": "baseline_literal"}
# An experiment with both remedies (leaky critic, saturation cost) is its name plus this.
REMEDIED = "_freed"

COLUMNS = ("Table 4.1, literally", "chosen setting", "with both remedies")
# The table's headers for those columns, short enough to leave the reasons room.
HEADERS = ("thesis's text", "chosen setting", "both remedies")
NOT_RUN = "not run"


def counterparts(claim: Claim, mapping: dict[str, str]) -> dict[str, str] | None:
    """The claim's experiments renamed to a column's, or None unless all of them have one."""
    if all(n in mapping for n in claim.experiments):
        return {n: mapping[n] for n in claim.experiments}
    return None


def remedied_names(registry=None) -> dict[str, str]:
    """Each declared experiment whose remedied twin is declared too, mapped to that twin."""
    declared = (registry or load_registry()).declared
    return {n: n + REMEDIED for n in declared if n + REMEDIED in declared}


def load_shown(names, profile: str | None = None) -> dict[str, Shown]:
    """The results the table reads. The evaluation chapter's experiments come through
    `results` (a smoke run stands in where the profile's is missing); any other, declared
    but pending, only where stored, since this table never starts a run."""
    profile = profile or book_profile()
    shown = {}
    for name in dict.fromkeys(names):
        if name in EVALUATION_EXPERIMENTS:
            shown[name] = results(name, profile)
            continue
        stored = load_stored(name, profile)
        if stored is not None and stored.trials:
            shown[name] = Shown(stored, profile, profile)
    return shown


def needed(registry=None) -> list[str]:
    """Every experiment the table may read, its claims' and their counterparts'."""
    freed = remedied_names(registry)
    names = [n for c in CLAIMS for n in c.experiments]
    names += [LITERAL[n] for n in names if n in LITERAL]
    names += [freed[n] for n in names if n in freed]
    names += [n for _, names_, _, _ in OTHERS for n in names_]
    return list(dict.fromkeys(names + future_claim_experiments()))


# Said beside a verdict that half or more of the later half's evaluations would reverse
# (`claims.reversed_in_later_half`), with its counts: it rests on where training stopped.
# Its count is the summary's ("rule holds in the later half"), with a word of contrast:
# "reproduced (its rule holds at 2 of 6 ...)" read as support.
FRAGILE = {True: "but its rule holds at only {held} of {late} later-half evaluations",
           False: "yet its rule holds at {held} of {late} later-half evaluations"}


def column_verdict(claim: Claim, shown: dict[str, Shown], mapping: dict[str, str] | None) -> str:
    """The claim's verdict with its experiments swapped for a column's; "" (a dash in the
    table) where the column has no counterpart of each declared (None), and ``not run``
    where they are declared but not all stored: the intro's key reads the two apart."""
    if mapping is None:
        return ""
    if not all(m in shown for m in mapping.values()):
        return NOT_RUN
    return decide(claim, with_twins(shown, mapping))[0]


def column_fragile(claim: Claim, shown: dict[str, Shown],
                   mapping: dict[str, str] | None) -> tuple[int, int] | None:
    """Where the later half does not back the column's verdict (as `column_verdict`
    swaps its experiments), at how many of its evaluations the rule holds: the glance cell
    then says so (FRAGILE). Else None, and None where the column has no verdict."""
    if mapping is None or not all(m in shown for m in mapping.values()):
        return None
    return reversed_in_later_half(claim, with_twins(shown, mapping))


# Reasons: each a template over the stored results, at most REASON_WORDS words.

def _count(mask) -> str:
    return of_trials(np.asarray(mask, bool), between="/")


def _balance(s: Shown) -> str:
    return _count(final_outcomes(s.result)["balances"])


def _pins(s: Shown) -> str:
    return _count(pinned(s.result))


def _in_band(s: Shown) -> str:
    return _count(upright_band_steps(s.result) > 0)


def _reference(s, objective=None):
    chosen = (f"Chosen setting: {_balance(s['baseline'])} balance, and in "
              f"{late_balance_text(s['baseline'].result)} later-half tests.")
    freed = s.get("baseline" + REMEDIED)
    if freed is not None:  # the third column's verdict needs its count too
        chosen += f" Both remedies: {_balance(freed)} balance."
    literal = s.get("baseline_literal")
    if literal is None:
        return chosen
    why = ""
    if objective is not None:
        why = ("; its objective prefers the swing-up" if objective.asks_for_swing_up else
               "; its objective prefers never swinging up")
    return f"Thesis's text: {_balance(literal)} balance{why}. " + chosen


def _batch_norm(s):
    # The rule asks it of each placement: say which placement meets it.
    parts = []
    for name, label in BATCH_NORM_PLACEMENTS:
        o = final_outcomes(s[name].result)
        # Which half of the rule fails, so that a reader need not work it out from the counts.
        parts.append(f"{label} {placement_miss(s[name]) or 'passes'} "
                     f"({_count(o['swings_up'])} swing up, {_count(o['balances'])} balance)")
    # The claim is on batch normalization, so one placement that fails the rule fails it.
    return "Both placements must pass. " + parts[0][0].upper() + parts[0][1:] + "; " \
        + "; ".join(parts[1:]) + "."


def _worse(name):
    def reason(s):
        m = float(np.median(final_outcomes(s[name].result)["return"]))
        q25 = float(np.percentile(final_outcomes(s["baseline"].result)["return"], 25))
        push = constant_push_returns(s[name].result.experiment.task)
        return (f"Median final return {whole(m)}, against the reference's lower quartile "
                f"{whole(q25)}; {_pins(s[name])} end pinned at a rail, where a constant push "
                f"scores {whole(push.min())} to {whole(push.max())}.")
    return reason


def _sparse(name):
    """A sparse claim on one experiment: where its actors end, with and without the remedies."""
    def reason(s):
        text = (f"Chosen setting: {_pins(s[name])} actors end pinned at a rail, "
                f"{_in_band(s[name])} reach the band.")
        freed = s.get(name + REMEDIED)
        if freed is not None:
            # Figure 5.9's rule counts the trials that balance: reaching the band is not it.
            text += f" Both remedies: {_in_band(freed)} reach it, {_balance(freed)} balance."
        return text
    return reason


def _band_steps_median(s: Shown) -> float:
    return float(np.median(upright_band_steps(s.result)))


def _band_median(s: Shown) -> str:
    return whole(_band_steps_median(s))


def _sparse_pair(before, after, label_before, label_after):
    """A sparse claim that `after` beats `before`: the band's steps, with the remedies too."""
    def reason(s):
        if max(_band_steps_median(s[n]) for n in (before, after)) == 0:
            # Both at zero: the rule has no help to find, and says so rather than "worse".
            text = (f"Chosen setting: a tie at zero band steps ({label_before} and "
                    f"{label_after} both); {_pins(s[after])} pinned.")
        else:
            text = (f"Chosen setting ({label_after}): {_pins(s[after])} pinned at a rail, "
                    f"{_in_band(s[after])} in the band.")
        freed = [s.get(n + REMEDIED) for n in (before, after)]
        if None not in freed:
            text += (f" Both remedies: median band steps {_band_median(freed[1])} ({label_after}), "
                     f"{_band_median(freed[0])} ({label_before}).")
        return text
    return reason


def _shift(s):
    # Which start is the zero one is read off the data, as the claim's rule does.
    zero, negative = sorted((s["baseline"], s["reward_shift"]),
                            key=lambda x: abs(float(np.median(trial_returns(x.result)[:, 0]))))
    lead = int(final_outcomes(negative.result)["balances"].sum()) - int(
        final_outcomes(zero.result)["balances"].sum())
    return (f"{_balance(negative)} balance with the reward negative while the pole hangs, "
            f"{_balance(zero)} with the one near zero."
            + (" One trial makes the difference." if abs(lead) == 1 else ""))


REASONS: dict[str, Callable] = {
    "5.2": _reference, "5.3": _batch_norm, "5.4": _worse("no_target_network"),
    "5.5": _worse("no_replay"), "5.6": _sparse("sparse_k1_warmup10k"),
    "5.7": _sparse_pair("sparse_k1_warmup10k", "sparse_k4_warmup10k", "k=1", "k=4"),
    "5.8": _sparse_pair("sparse_k4_warmup10k", "sparse_k4_warmup50k", "10k", "50k"),
    "5.9": _sparse("sparse_k4_warmup100k"), "section 5.1": _shift,
}


def _beside_ddpg(name, what):
    def reason(s):
        m = float(np.median(final_outcomes(s[name].result)["return"]))
        r = float(np.median(final_outcomes(s["baseline"].result)["return"]))
        return (f"{what}: {_balance(s[name])} balance, median final return {whole(m)}; "
                f"the reference: {_balance(s['baseline'])}, {whole(r)}.")
    return reason


# The cross-check passes when at least this share of its trials balances at the end.
STOCK_LEARNS = 0.5


def _cross_check(s):
    # What the count says of the agent: stock settings that learn rule out a gross defect.
    learns = final_outcomes(s["sb3_defaults"].result)["balances"].mean() >= STOCK_LEARNS
    return (f"Stock settings on dm_control's reward: {_balance(s['sb3_defaults'])} balance, "
            + ("so the agent has no gross defect." if learns else
               "too few: look for a defect in the agent first."))


# The book's own comparisons, not claims of the thesis: (what it is, its experiments, the
# book's figure of it, reason).
OTHERS = (
    ("DQN with discretised forces, beside DDPG", ("dqn", "baseline"), "evaluation#fig-dqn",
     _beside_ddpg("dqn", "DQN")),
    ("The exploration noise stepped as stable-baselines3 steps it, not as the author's code did",
     ("noise_sb3_reading", "baseline"),
     "evaluation#fig-shift-noise", _beside_ddpg("noise_sb3_reading", "That noise")),
    ("Stable-baselines3's defaults, as a cross-check", ("sb3_defaults",),
     "evaluation#fig-sb3-defaults", _cross_check),
)


@dataclasses.dataclass(frozen=True)
class GlanceRow:
    figure: str           # the thesis's figure, or "" for the book's own comparisons
    anchor: str           # "page#label" of the book's figure
    finding: str          # the claim, or what the comparison is
    verdicts: tuple[str, str, str]  # per COLUMNS
    measure: str
    reason: str
    future: bool = False  # a hope of the thesis's future work, run here, not a finding of it
    # Per COLUMNS: where half or more of the later half's evaluations would reverse it, at
    # how many of them the rule holds (held, evaluations); else None.
    fragile: tuple = (None, None, None)


def rows(shown: dict[str, Shown], objective=None, registry=None) -> list[GlanceRow]:
    """One row per claim, in the thesis's order, then one per comparison of OTHERS whose
    experiments are all shown. `objective` (a `reward_objective.Verdict` for the thesis's
    reward at the literal run's step, or None) gives the literal run's reason its why."""
    freed = remedied_names(registry)
    out = []
    for claim in CLAIMS:
        literal, remedied = counterparts(claim, LITERAL), counterparts(claim, freed)
        verdicts = (column_verdict(claim, shown, literal), decide(claim, shown)[0],
                    column_verdict(claim, shown, remedied))
        fragile = (column_fragile(claim, shown, literal), reversed_in_later_half(claim, shown),
                   column_fragile(claim, shown, remedied))
        reason = REASONS[claim.figure]
        out.append(GlanceRow(claim.figure, claim.anchor, claim.text, verdicts, claim.measure,
                             reason(shown, objective) if claim.figure == "5.2" else reason(shown),
                             fragile=fragile))
    for finding, names, anchor, reason in OTHERS:
        if all(n in shown for n in names):
            out.append(GlanceRow("", anchor, finding,
                                 ("", "not a claim of the thesis", ""),
                                 "trials balancing; median final return", reason(shown)))
    for claim in FUTURE_CLAIMS:
        if all(n in shown for n in claim.experiments):
            verdict, measured = decide(claim, shown)
            out.append(GlanceRow(claim.figure, claim.anchor, claim.text, ("", as_hope(verdict), ""),
                                 claim.measure, _short_test(measured), future=True,
                                 fragile=(None, reversed_in_later_half(claim, shown), None)))
    return out


def _short_test(measured: str) -> str:
    """What a rule measured, its rank-sum bracket cut to the p-value: short enough for a
    glance, yet a verdict on two groups that barely differ says so where it is read (the
    chapter and the summary give the trials counted too)."""
    return re.sub(r" \(rank-sum (p = [^,)]*)[^)]*\)", r" (rank-sum \1)", measured)


def findings(profile: str | None = None) -> list[GlanceRow]:
    """The table's rows from the stored results of the book's profile, with the literal
    run's objective read from the stored `reward_objective` analysis where it is stored."""
    shown = load_shown(needed(), profile)
    literal, objective = shown.get(LITERAL["baseline"]), None
    try:
        analysis = load_analysis("reward_objective")
    except ExperimentNotRun:
        analysis = None
    if analysis is not None and literal is not None:
        e = literal.result.experiment
        objective = reward_objective.thesis_reward_verdict(
            analysis, e.task.control_timestep, e.agent.discount)
    return rows(shown, objective)


def short_verdict(verdict: str, fragile: tuple[int, int] | None = None) -> tuple[str, str]:
    """A verdict as a glance cell shows it, and the cell's class: the side first, then, in
    brackets, what limits it (another profile, the trials stored so far, or, where
    `fragile` gives (held, evaluations), at how few later-half evaluations a positive
    verdict's rule holds, or at how many a negative one's does)."""
    if verdict == NOT_RUN:
        return "not run", "verdict-none"
    side = next((s for s in ("not reproduced", "reproduced", "not tested", "does not hold",
                             "holds") if verdict.startswith(s)), verdict)
    notes = []
    if side == "not tested":
        notes.append(verdict[len("not tested ("):].split(")")[0])
    if "(provisional: " in verdict:
        count = verdict.split("(provisional: ", 1)[1]  # the note closes the verdict
        notes.append(count.removesuffix(")") + " so far")
    if fragile:
        held, late = fragile
        notes.append(FRAGILE[side in ("reproduced", "holds")].format(held=held, late=late))
    text = side + (f" ({'; '.join(notes)})" if notes else "")
    css = {"reproduced": "verdict-yes", "not reproduced": "verdict-no", "holds": "verdict-yes",
           "does not hold": "verdict-no"}.get(side, "verdict-none")
    return text, css


def cited(figure: str) -> str:
    """Where the thesis says it: "Fig. 5.2" or "§5.1". A bare "5.1" under a "Fig." header
    was read as a missing figure."""
    return f"Fig. {figure}" if figure[:1].isdigit() else figure.replace("section ", "§")


def table_html(found: list[GlanceRow]) -> str:
    """The rows as an HTML table: the first cell links to the book's figure, the claim
    carries its measure beneath it, and each verdict cell is classed by its side."""
    head = ["thesis", "the thesis found", *HEADERS, "why"]
    lines = ['<table class="glance-table">', "<thead><tr>"
             + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr></thead>", "<tbody>"]
    for r in found:
        page, label = r.anchor.split("#")
        shown_figure = (f"future {cited(r.figure)}" if r.future else cited(r.figure)) \
            if r.figure else "book"
        cells = [f'<td><a href="{page}.html#{label}">{html.escape(shown_figure)}</a></td>',
                 f"<td>{html.escape(r.finding)}<br><small>measure: "
                 f"{html.escape(r.measure)}</small></td>"]
        for verdict, fragile in zip(r.verdicts, r.fragile):
            if not verdict:
                # A setting this row's runs were never declared on: a dash, not a blank that
                # reads as a missing result (those say "not run").
                cells.append('<td class="verdict-none" title="not declared on this setting">'
                             '–</td>')
                continue
            text, css = short_verdict(verdict, fragile) if verdict != "not a claim of the thesis" else \
                ("no claim", "verdict-none")
            cells.append(f'<td class="{css}">{html.escape(text)}</td>')
        cells.append(f"<td>{html.escape(r.reason)}</td>")
        lines.append("<tr>" + "".join(cells) + "</tr>")
    lines.append("</tbody></table>")
    return "\n".join(lines)


def tally(found: list[GlanceRow]) -> str:
    """The chosen setting's verdicts counted, as a sentence."""
    claimed = [r.verdicts[1] for r in found if r.figure and not r.future]
    n = {side: sum(v.startswith(side) for v in claimed)
         for side in ("reproduced", "not reproduced", "not tested")}
    untested = (f", and {n['not tested']} {agree(n['not tested'], 'is', 'are')} not tested"
                if n["not tested"] else "")
    return (f"On the chosen setting, {n['reproduced']} of the thesis's {len(claimed)} claims "
            f"{agree(n['reproduced'], 'reproduces', 'reproduce')}, {n['not reproduced']} "
            f"{agree(n['not reproduced'], 'does', 'do')} not{untested}.")


__all__ = ["COLUMNS", "GlanceRow", "LITERAL", "REASON_WORDS", "REMEDIED", "counterparts",
           "short_verdict",
           "findings", "load_shown", "which", "needed", "remedied_names", "rows", "table_html", "tally"]


def which(found: list[GlanceRow]) -> str:
    """The thesis figures on each side of the chosen setting's verdicts, as a sentence."""
    sides = {"reproduced": [], "not reproduced": []}
    for r in found:
        if r.figure and not r.future:
            side = "not reproduced" if r.verdicts[1].startswith("not reproduced") else \
                "reproduced" if r.verdicts[1].startswith("reproduced") else None
            if side:
                sides[side].append(r.figure)
    def named(figure):  # prose spells a section out; only the table's cell is short
        return f"Fig. {figure}" if figure[:1].isdigit() else figure

    parts = [f"{side.capitalize()} on the chosen setting: {', '.join(map(named, figures))}."
             for side, figures in sides.items() if figures]
    return " ".join(parts)
