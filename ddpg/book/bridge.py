"""What the book shows of the bridge from the stock setting that learns here to Table 4.1,
one change at a time, both ways: which points learn, how much each value slows the stock
end, and what the critic's L2 does. It reads stored results only
(`ddpg.experiments.loading.load_stored`): a point not yet run is reported as such, never
run from a chapter (the bridge takes hours on a CPU)."""
from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from ddpg.book.tables import signed_whole, whole
from ddpg.book.measures import trial_returns
from ddpg.book.significance import rank_sum_p
from ddpg.experiments.loading import load_stored
from ddpg.experiments.registry import PAIR_JOIN, Registry, load_registry
from ddpg.experiments.store import DamagedResult, ExperimentResult


LEARNED_RETURN = 400.0  # a swing-up reward test return above this: swung up and held a while


class BridgeRow(NamedTuple):
    side: str
    change: str | None
    experiment: str
    result: ExperimentResult | None
    problem: str | None = None  # what is wrong with a damaged stored result

    @property
    def changes(self) -> tuple[str, ...]:
        """The changes made at this point: none at an end, two for a declared pair."""
        return tuple(self.change.split(PAIR_JOIN)) if self.change else ()


def bridge_rows(name: str = "bridge", profile: str = "pilot",
                registry: Registry | None = None) -> list[BridgeRow]:
    """Every point of a bridge with its stored result (None where not run yet or damaged)."""
    registry = registry or load_registry()
    rows = []
    for p in registry.bridges[name]:
        try:
            rows.append(BridgeRow(p.side, p.change, p.experiment,
                                  load_stored(p.experiment, profile, registry)))
        except DamagedResult as damage:
            rows.append(BridgeRow(p.side, p.change, p.experiment, None, damage.short))
    return rows


def _trial_counts(rows: list[BridgeRow], label, unit: str = "") -> str:
    """"LABEL k of n, ..." for stored points: how many of its declared trials each holds."""
    return ", ".join(f"{label(r)} {len(r.result.trials)} of {r.result.trials_declared}{unit}"
                     for r in rows)


def bridge_status(rows: list[BridgeRow]) -> str:
    """How far the bridge has run: how many points hold all their trials, some, or none
    (damaged counted apart)."""
    full = [r for r in rows if r.result is not None and r.result.complete]
    some = [r for r in rows if r.result is not None and not r.result.complete]
    damaged = [r for r in rows if r.result is None and r.problem]
    if len(full) == len(rows):
        return f"All {len(rows)} points of the bridge have all their trials stored"
    counts = [f"{len(full)} of the bridge's {len(rows)} points have all their trials stored"]
    if some:
        counts.append(f"{len(some)} {'has' if len(some) == 1 else 'have'} some of them "
                      f"({_trial_counts(some, lambda r: r.experiment)})")
    if damaged:
        counts.append(f"{len(damaged)} {'is' if len(damaged) == 1 else 'are'} damaged")
    unrun = len(rows) - len(full) - len(some) - len(damaged)
    if unrun:
        counts.append(f"{unrun} {'has' if unrun == 1 else 'have'} not run yet")
    return "So far " + ", ".join(counts[:-1]) + (" and " if len(counts) > 1 else "") + counts[-1]


def learning_measures(result: ExperimentResult) -> dict:
    """Per trial: final test return, and the first evaluation step above LEARNED_RETURN
    (nan if never)."""
    returns = trial_returns(result)  # (trials, evaluations)
    above = returns > LEARNED_RETURN
    first = np.where(above.any(1), result.eval_steps[np.argmax(above, 1)].astype(float), np.nan)
    return {"final": returns[:, -1], "first_above": first, "learned": returns[:, -1] > LEARNED_RETURN}


def steps_to_learn(result: ExperimentResult) -> float:
    """The median over trials of the step at which a trial first tests above LEARNED_RETURN,
    a trial that never does counting as beyond the budget (inf). Unlike a median over the
    trials that passed, it cannot make a point that leaves most trials stuck look fast: with
    half its trials stuck or more, the point is beyond the budget."""
    first = learning_measures(result)["first_above"]
    return float(np.median(np.where(np.isfinite(first), first, np.inf)))


def _steps_text(steps: float) -> str:
    return "beyond the budget" if np.isinf(steps) else f"{steps:,.0f} steps"


def slowdown_sentence(end: BridgeRow, points: list[BridgeRow]) -> str:
    """How much later than the stock end each of its points' trials first pass the
    threshold (by `steps_to_learn`), slowest first, with the factor where both get there
    within the budget."""
    base = steps_to_learn(end.result)
    spacing = int(np.diff(end.result.eval_steps[:2])[0]) if len(end.result.eval_steps) > 1 else 0
    timed = sorted(((steps_to_learn(r.result), r.change) for r in points), reverse=True)
    parts = [f"{change} {_steps_text(steps)}"
             + (f" (x{steps / base:.1f})" if np.isfinite(steps) and np.isfinite(base) and base > 0
                else "") for steps, change in timed]
    return (f"By the median step at which a trial first tests above the threshold (a trial "
            f"that never does counts as beyond the budget; tests every {spacing:,} steps), the "
            f"stock end gets there at {_steps_text(base)}, and with one Table 4.1 value, slowest "
            f"first: " + ", ".join(parts) + ".")


def bridge_findings(rows: list[BridgeRow]) -> str:
    """What the bridge's stored points say so far, as sentences built from them: at the
    Table 4.1 end, which single stock value (if any) makes it learn and which moves the
    returns most; at the stock end, which single Table 4.1 value breaks learning and how much
    each slows it."""
    def median(row):
        return float(np.median(learning_measures(row.result)["final"]))

    def learned(row):
        m = learning_measures(row.result)["learned"]
        return int(m.sum()), len(m)

    def ends(side):  # the end, and its single changes (run, and declared)
        end = next((r for r in rows if r.side == side and r.change is None and r.result), None)
        points = [r for r in rows if r.side == side and len(r.changes) == 1 and r.result is not None]
        total = len([r for r in rows if r.side == side and len(r.changes) == 1])
        return end, points, total

    def partly(points):  # which of the points run so far hold only some of their trials
        partial = [r for r in points if not r.result.complete]
        if not partial:
            return ""
        return (f" ({len(partial)} of them only partly: "
                f"{_trial_counts(partial, lambda r: r.change, ' trials')})")

    parts = []
    end, points, total = ends("thesis")
    if end is not None and points:
        learners = [r for r in points if learned(r)[0] > 0]
        best = max(points, key=median)
        text = (f"At the Table 4.1 end (median final return {whole(median(end))}, "
                f"{learned(end)[0]} of {learned(end)[1]} trials learned), {len(points)} of the "
                f"{total} single stock values have run{partly(points)}. ")
        if learners:
            text += "With " + ", ".join(
                f"{r.change} back at its stock value {learned(r)[0]} of {learned(r)[1]} trials "
                f"learned" for r in learners) + ". "
        else:
            text += "None of them alone makes a trial learn within the budget. "
        text += (f"The largest change in the median comes from undoing {best.change} "
                 f"({whole(median(best))}, {signed_whole(median(best) - median(end))}; rank-sum "
                 f"p = {p_against_end(rows, best):.2f} against the end's final returns).")
        for pair in (r for r in rows if len(r.changes) == 2 and r.result is not None):
            text += (f" With {' and '.join(pair.changes)} undone together, {learned(pair)[0]} "
                     f"of {learned(pair)[1]} trials learned (median {whole(median(pair))}).")
        parts.append(text)
    end, points, total = ends("stock")
    if end is not None:
        text = (f"At the stock end {learned(end)[0]} of {learned(end)[1]} trials learned "
                f"(median {whole(median(end))})")
        if points:
            breakers = [r for r in points if median(r) <= LEARNED_RETURN]
            text += (f"; of the {len(points)} of {total} single Table 4.1 values run there"
                     f"{partly(points)}, "
                     + (", ".join(f"{r.change} (median {whole(median(r))}, p = "
                                  f"{p_against_end(rows, r):.2f})" for r in breakers)
                        + (" brings" if len(breakers) == 1 else " bring")
                        + " the median below the threshold" if breakers
                        else "none brings the median below the threshold"))
        text += "."
        if points:
            text += " " + slowdown_sentence(end, points)
        parts.append(text)
    if not parts:
        return "No point of the bridge has run yet."
    return " ".join(parts)


def end_of(rows: list[BridgeRow], row: BridgeRow) -> BridgeRow | None:
    """The end a point of the bridge is changed from, where it has run (None for an end)."""
    if not row.change:
        return None
    return next((r for r in rows if r.side == row.side and not r.change and r.result), None)


def p_against_end(rows: list[BridgeRow], row: BridgeRow) -> float | None:
    """The exact rank-sum p-value of a point's final returns against its end's (None for
    an end, or where either has not run)."""
    end = end_of(rows, row)
    if end is None or row.result is None:
        return None
    return rank_sum_p(learning_measures(row.result)["final"], learning_measures(end.result)["final"])


FIRST_ABOVE = "steps to a test return above the threshold"  # the bridge table's column


def bridge_table(rows: list[BridgeRow]):
    """One row per point of the bridge, with its end, its change and, where it has run, its
    learning measures and p-value against its end."""
    import pandas as pd

    table = []
    for row in rows:
        where = "stock end" if row.side == "stock" else "Table 4.1 end"
        values = "stock values" if len(row.changes) > 1 else "stock value"
        what = (f"+ {row.change}" if row.side == "stock" else f"- {row.change} ({values})") \
            if row.change else "(itself)"
        entry = {"end": where, "change": what}
        if row.result is None:
            entry.update({"trials": f"damaged ({row.problem})" if row.problem else "not run yet",
                          "learned": "", "median final return": "",
                          FIRST_ABOVE: "", "p against its end": ""})
        else:
            m = learning_measures(row.result)
            passed = np.isfinite(m["first_above"])
            declared = row.result.trials_declared
            entry.update({"trials": str(len(m["final"])) if row.result.complete
                          else f"{len(m['final'])} of {declared}",
                          "learned": f"{int(m['learned'].sum())} of {len(m['learned'])}",
                          "median final return": whole(np.median(m["final"])),
                          # Over the trials that passed, which a trial that fell back
                          # again counts in but "learned" does not: say how many they are.
                          FIRST_ABOVE: f"{np.median(m['first_above'][passed]):,.0f} (median of "
                          f"{int(passed.sum())} of {len(passed)})" if passed.any() else "never"})
        p = p_against_end(rows, row)
        entry["p against its end"] = "" if p is None else f"{p:.2f}"
        table.append(entry)
    return pd.DataFrame(table).set_index(["end", "change"])


def bridge_figure(rows: list[BridgeRow]):
    """Median final return (bars) and each trial (dots) of every point run so far."""
    import matplotlib.pyplot as plt

    done = [r for r in rows if r.result is not None]
    fig, ax = plt.subplots(figsize=(7.0, 0.35 * max(len(done), 2) + 1.0))
    for i, row in enumerate(done):
        m = learning_measures(row.result)
        colour = "tab:green" if row.side == "stock" else "tab:purple"
        ax.barh(i, np.median(m["final"]), color=colour, alpha=0.35)
        ax.plot(m["final"], np.full(len(m["final"]), i), "o", color=colour, ms=3)
    labels = [(("stock + " if r.side == "stock" else "Table 4.1 - ") + r.change) if r.change
              else ("stock end" if r.side == "stock" else "Table 4.1 end") for r in done]
    ax.set_yticks(range(len(done)), labels, fontsize=7)
    ax.axvline(LEARNED_RETURN, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("test return at the end of the budget (dm_control's swing-up reward)", fontsize=8)
    ax.invert_yaxis()
    fig.tight_layout()
    return fig


def _point_label(row: BridgeRow) -> str:
    if row.change:
        return ("stock + " if row.side == "stock" else "Table 4.1 - ") + row.change
    return "stock end" if row.side == "stock" else "Table 4.1 end"


def critic_estimates(result: ExperimentResult) -> tuple[np.ndarray, np.ndarray]:
    """The steps at which each training chunk ended and, per chunk, the median over trials
    of the critic's mean Q on its minibatches (nan while the warm-up stores transitions)."""
    q = result.metrics["metric_q_mean"]  # (trials, chunks)
    steps = result.eval_steps[1:q.shape[1] + 1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # chunks all in the warm-up: nan
        return steps, np.nanmedian(q, axis=0)


def bridge_curves(rows: list[BridgeRow], change: str = "critic_l2"):
    """Over training, for the two ends and the points that move `change`: the median test
    return (left) and the median of the critic's mean estimate Q (right)."""
    import matplotlib.pyplot as plt

    chosen = [r for r in rows if r.result is not None and (not r.changes or change in r.changes)]
    fig, (left, right) = plt.subplots(1, 2, figsize=(8.0, 3.0))
    for row in chosen:
        with_it = (row.side == "stock") == (change in row.changes)
        style = dict(color="tab:green" if row.side == "stock" else "tab:purple",
                     ls="--" if with_it else ":" if len(row.changes) > 1 else "-",
                     lw=1.2, label=_point_label(row))
        left.plot(row.result.eval_steps, np.median(trial_returns(row.result), axis=0), **style)
        right.plot(*critic_estimates(row.result), **style)
    left.axhline(LEARNED_RETURN, color="0.5", lw=0.8, ls=":")
    left.set_ylabel("median test return", fontsize=8)
    right.set_ylabel("median of the critic's mean Q", fontsize=8)
    for ax in (left, right):
        ax.xaxis.set_major_formatter(plt.FuncFormatter(lambda x, _: f"{x / 1000:.0f}k"))
        ax.set_xlabel("environment steps", fontsize=8)
        ax.tick_params(labelsize=7)
    left.legend(fontsize=7)
    fig.tight_layout()
    return fig


def critic_l2_finding(rows: list[BridgeRow], change: str = "critic_l2") -> str:
    """A sentence on the critic's estimates with and without `change`, at each end where
    both points have run, built from the stored metrics."""
    parts = []
    for side, with_it, without in (("thesis", None, change), ("stock", change, None)):
        a = next((r for r in rows if r.side == side and r.change == with_it and r.result), None)
        b = next((r for r in rows if r.side == side and r.change == without and r.result), None)
        if a is None or b is None:
            continue
        qa, qb = critic_estimates(a.result)[1][-1], critic_estimates(b.result)[1][-1]
        ra = np.median(trial_returns(a.result)[:, -1])
        rb = np.median(trial_returns(b.result)[:, -1])
        end = "the Table 4.1 end" if side == "thesis" else "the stock end"
        parts.append(f"at {end}, the critic's median mean estimate at the end of the budget "
                     f"is {qa:.1f} with the L2 and {qb:.1f} without it (median final returns "
                     f"{whole(ra)} and {whole(rb)})")
    if not parts:
        return ""
    return "Measured on the stored runs, " + "; ".join(parts) + "."
