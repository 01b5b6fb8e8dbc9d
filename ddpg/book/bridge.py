"""What the book shows of the bridge from the stock setting that learns here to Table 4.1,
one change at a time, both ways: which points learn, how much each value slows the stock
end, and what the critic's L2 does. It reads stored results only
(`ddpg.experiments.loading.load_stored`): a point not yet run is reported as such, never
run from a chapter (the bridge takes hours on a CPU)."""
from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from ddpg.book.tables import agree, shown_difference, signed_whole, whole
from ddpg.book.measures import trial_returns
from ddpg.book.significance import rank_sum_p
from ddpg.experiments.loading import load_stored
from ddpg.experiments.registry import PAIR_JOIN, Registry, load_registry
from ddpg.experiments.store import DamagedResult, ExperimentResult


LEARNED_RETURN = 400.0  # a swing-up reward test return above this: swung up and held a while

# What each change of the bridge is, for sentences: its identifier (the tables' "change"
# column) reads as code in prose. A change not named here is named by its identifier.
CHANGE_NAMES = {
    "batch_32": "Table 4.1's minibatch size",
    "actor_lr_1e-4": "Table 4.1's policy learning rate",
    "tau_1e-3": "Table 4.1's target update rate",
    "critic_l2": "the critic's L2 weight decay",
    "warmup_50k": "the author's warm-up",
    "authors_noise": "the author's exploration noise",
    "small_final_layers": "the author's small final layers",
    "thesis_state": "the thesis's state observation",
    "terminal_time_limit": "the terminal time limit",
}


def change_name(change: str) -> str:
    """A change of the bridge as prose names it (`CHANGE_NAMES`)."""
    return CHANGE_NAMES.get(change, change)


def _names(changes, join: str = "and") -> str:
    """"a", "a and b", "a, b and c" (or another joining word)."""
    names = [change_name(c) for c in changes]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + f" {join} " + names[-1]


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


def bridge_status(rows: list[BridgeRow]) -> str:
    """How far the bridge has run: how many points hold all their trials, some, or none
    (damaged counted apart). Which points, and how many trials each holds, the table says."""
    full = [r for r in rows if r.result is not None and r.result.complete]
    some = [r for r in rows if r.result is not None and not r.result.complete]
    damaged = [r for r in rows if r.result is None and r.problem]
    if len(full) == len(rows):
        return f"All {len(rows)} points of the bridge have all their trials stored"
    counts = [f"{len(full)} of the bridge's {len(rows)} points have all their trials stored"]
    if some:
        counts.append(f"{len(some)} {agree(len(some), 'has', 'have')} some of them")
    if damaged:
        counts.append(f"{len(damaged)} {agree(len(damaged), 'is', 'are')} damaged")
    unrun = len(rows) - len(full) - len(some) - len(damaged)
    if unrun:
        counts.append(f"{unrun} {agree(unrun, 'has', 'have')} not run yet")
    return "So far " + ", ".join(counts[:-1]) + (" and " if len(counts) > 1 else "") + counts[-1]


def learning_measures(result: ExperimentResult) -> dict:
    """Per trial: final test return, and the first evaluation step above LEARNED_RETURN
    (nan if never)."""
    returns = trial_returns(result)  # (trials, evaluations)
    above = returns > LEARNED_RETURN
    first = np.where(above.any(1), result.eval_steps[np.argmax(above, 1)].astype(float), np.nan)
    return {"final": returns[:, -1], "first_above": first,
            "learned": returns[:, -1] > LEARNED_RETURN}


def steps_to_learn(result: ExperimentResult) -> float:
    """The median over trials of the step at which a trial first tests above LEARNED_RETURN,
    a trial that never does counting as beyond the budget (inf). Unlike a median over the
    trials that passed, it cannot make a point that leaves most trials stuck look fast: with
    half its trials stuck or more, the point is beyond the budget."""
    first = learning_measures(result)["first_above"]
    return float(np.median(np.where(np.isfinite(first), first, np.inf)))


def _steps_text(steps: float) -> str:
    return "beyond the budget" if np.isinf(steps) else f"{steps:,.0f} steps"


def _slowdown(points: list[BridgeRow]) -> list[tuple[float, str]]:
    """(steps_to_learn, change) of each point, slowest first."""
    return sorted(((steps_to_learn(r.result), r.change) for r in points), reverse=True)


def slowdown_sentence(end: BridgeRow, points: list[BridgeRow]) -> str:
    """When the stock end's trials first pass the threshold (by `steps_to_learn`), and
    which single Table 4.1 values keep them from it within the budget; every point's
    steps and factor are `slowdown_table`'s."""
    base = steps_to_learn(end.result)
    spacing = int(np.diff(end.result.eval_steps[:2])[0]) if len(end.result.eval_steps) > 1 else 0
    never = [change for steps, change in _slowdown(points) if np.isinf(steps)]
    text = (f"By the median step at which a trial first tests above the threshold, the stock "
            f"end gets there at {_steps_text(base)}. A trial that never does counts as beyond "
            f"the budget, and the tests come every {spacing:,} steps. ")
    if never:
        return text + (f"With any one of {_names(never, 'or')}, it is beyond the budget."
                       if len(never) > 1 else f"With {_names(never)}, it is beyond the budget.")
    return text + "With each single Table 4.1 value, it gets there within the budget."


def slowdown_table(end: BridgeRow, points: list[BridgeRow]):
    """The stock end and each of its points, slowest first: the median step at which a
    trial first tests above the threshold (`steps_to_learn`), and how many times the end's."""
    import pandas as pd

    base = steps_to_learn(end.result)
    rows = [{"change": "(the stock end itself)", "median step of the first test above "
             "the threshold": _steps_text(base), "against the stock end": ""}]
    for steps, change in _slowdown(points):
        factor = steps / base if np.isfinite(steps) and np.isfinite(base) and base > 0 else None
        rows.append({"change": f"+ {change_name(change)}",
                     "median step of the first test above the threshold": _steps_text(steps),
                     "against the stock end": "" if factor is None else f"x{factor:.1f}"})
    return pd.DataFrame(rows).set_index("change")


def _median(row: BridgeRow) -> float:
    return float(np.median(learning_measures(row.result)["final"]))


def _learned(row: BridgeRow) -> tuple[int, int]:
    m = learning_measures(row.result)["learned"]
    return int(m.sum()), len(m)


def _ends(rows: list[BridgeRow], side: str):
    """A side's end (where run), its single changes that have run, and how many it declares."""
    end = next((r for r in rows if r.side == side and r.change is None and r.result), None)
    points = [r for r in rows if r.side == side and len(r.changes) == 1 and r.result is not None]
    total = len([r for r in rows if r.side == side and len(r.changes) == 1])
    return end, points, total


def stock_points(rows: list[BridgeRow]) -> tuple[BridgeRow | None, list[BridgeRow]]:
    """The stock end (where run) and its single changes that have run: what
    `slowdown_sentence` and `slowdown_table` read."""
    end, points, _ = _ends(rows, "stock")
    return end, points


def _run_so_far(points: list[BridgeRow], total: int, what: str, where: str) -> str:
    """"All 9 single stock values have run there, 2 of them only partly." """
    partial = sum(not r.result.complete for r in points)
    if total == 1:  # one value declared: no count to give
        return (f"The only single {what[:-1]} has run {where}"
                + (", only partly" if partial else "") + ".")
    count = f"All {total}" if len(points) == total else f"{len(points)} of the {total}"
    return (f"{count} single {what} have run {where}"
            + (f", {partial} of them only partly" if partial else "") + ".")


def learning_changes(rows: list[BridgeRow]) -> list[str]:
    """The changes that, undone alone at the Table 4.1 end, make at least one trial learn:
    the values the bridge finds to stop Table 4.1 learning."""
    _, points, _ = _ends(rows, "thesis")
    return [r.change for r in points if _learned(r)[0] > 0]


def _breakers(rows: list[BridgeRow]) -> list[BridgeRow]:
    """The single Table 4.1 values that bring the stock end's median below the threshold."""
    _, points, _ = _ends(rows, "stock")
    return [r for r in points if _median(r) <= LEARNED_RETURN]


def breaking_counts(rows: list[BridgeRow]) -> list[tuple[str, int, int]]:
    """The changes that, added alone at the stock end, bring its median below the threshold,
    each with its trials that still learned and its trials: a median below the threshold may
    still leave some trials learning."""
    return [(r.change, *_learned(r)) for r in _breakers(rows)]


def bridge_reward(rows: list[BridgeRow]) -> str | None:
    """The reward every stored point of the bridge trains on (its stock end's)."""
    rewards = {r.result.experiment.task.reward for r in rows if r.result is not None}
    if len(rewards) > 1:
        raise ValueError(f"bridge: its points train on several rewards ({sorted(rewards)})")
    return next(iter(rewards), None)


def bridge_takeaway(rows: list[BridgeRow]) -> str:
    """The bridge's point in two sentences, from its stored points: which single stock value
    makes Table 4.1 learn, and which single Table 4.1 value breaks the stock end."""
    parts = []
    end, points, total = _ends(rows, "thesis")
    if end is not None and points:
        learners = [r for r in points if _learned(r)[0] > 0]
        among = "" if len(points) == total else f" (of the {len(points)} run so far)"
        if learners:
            counts = ", ".join(f"{_learned(r)[0]} of {_learned(r)[1]}" for r in learners)
            parts.append(f"Undone alone at the Table 4.1 end{among}, only "
                         f"{_names(r.change for r in learners)} "
                         f"{agree(len(learners), 'makes', 'make')} trials learn ({counts}).")
        else:
            parts.append(f"No single stock value{among} makes Table 4.1 learn within the budget.")
    end, points, total = _ends(rows, "stock")
    if end is not None and points:
        breakers = _breakers(rows)
        among = "" if len(points) == total else f" (of the {len(points)} run so far)"
        parts.append(f"Added alone at the stock end{among}, "
                     + (f"only {_names(r.change for r in breakers)} "
                        f"{agree(len(breakers), 'brings', 'bring')} the median final return "
                        "below the threshold." if breakers else
                        "no single Table 4.1 value brings the median final return below the "
                        "threshold."))
    return " ".join(parts) or "No point of the bridge has run yet."


def bridge_findings(rows: list[BridgeRow]) -> str:
    """What the bridge's stored points say so far, as short sentences built from them: at
    the Table 4.1 end, which single stock value (if any) makes it learn and which moves the
    returns most; at the stock end, which single Table 4.1 value breaks learning."""
    parts = []
    end, points, total = _ends(rows, "thesis")
    if end is not None and points:
        k, n = _learned(end)
        parts.append(f"At the Table 4.1 end, {k} of {n} trials learned (median final return "
                     f"{whole(_median(end))}).")
        parts.append(_run_so_far(points, total, "stock values", "there"))
        learners = [r for r in points if _learned(r)[0] > 0]
        parts += [f"With {change_name(r.change)} back at its stock value, {_learned(r)[0]} of "
                  f"{_learned(r)[1]} trials learned." for r in learners]
        if not learners:
            parts.append("None of them alone makes a trial learn within the budget.")
        best = max(points, key=_median)
        parts.append(f"Undoing {change_name(best.change)} moves the median most: to "
                     f"{whole(_median(best))} ({signed_whole(shown_difference(_median(best), _median(end)))}; "
                     f"rank-sum p = {p_against_end(rows, best):.2f} against the end).")
        for pair in (r for r in rows if len(r.changes) == 2 and r.result is not None):
            parts.append(f"With {_names(pair.changes)} undone together, {_learned(pair)[0]} of "
                         f"{_learned(pair)[1]} trials learned (median {whole(_median(pair))}).")
    end, points, total = _ends(rows, "stock")
    if end is not None:
        k, n = _learned(end)
        parts.append(f"At the stock end, {k} of {n} trials learned (median {whole(_median(end))}).")
        if points:
            parts.append(_run_so_far(points, total, "Table 4.1 values", "there"))
            breakers = _breakers(rows)
            parts.append(
                "Of these, " + ", ".join(f"{change_name(r.change)} (median {whole(_median(r))}, "
                                        f"p = {p_against_end(rows, r):.2f})" for r in breakers)
                + (" brings" if len(breakers) == 1 else " bring")
                + " the median below the threshold." if breakers
                else "None of them brings the median below the threshold.")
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
    return rank_sum_p(learning_measures(row.result)["final"],
                      learning_measures(end.result)["final"])


# The bridge table's column: over the trials that pass only, so it is not the slowdown
# table's median, in which a trial that never passes counts as beyond the budget.
FIRST_ABOVE = "step of the first test above the threshold, median of the trials that pass"


def bridge_table(rows: list[BridgeRow]):
    """One row per point of the bridge, with its end, its change and, where it has run, its
    learning measures and p-value against its end."""
    import pandas as pd

    table = []
    for row in rows:
        where = "stock end" if row.side == "stock" else "Table 4.1 end"
        values = "stock values" if len(row.changes) > 1 else "stock value"
        what = (f"+ {_changes_text(row)}" if row.side == "stock" else
                f"- {_changes_text(row)} ({values})") if row.change else "(itself)"
        entry = {"end": where, "change": what}
        if row.result is None:
            entry.update({"trials": f"damaged ({row.problem})" if row.problem else "not run yet",
                          "learned": "", "median final return": "",
                          FIRST_ABOVE: "", "p against its end": ""})
        else:
            m = learning_measures(row.result)
            passed = np.isfinite(m["first_above"])
            declared = row.result.trials_declared
            entry.update({"trials": f"{len(m['final'])} of {declared}",
                          "learned": f"{int(m['learned'].sum())} of {len(m['learned'])}",
                          "median final return": whole(np.median(m["final"])),
                          # Over the trials that passed, which a trial that fell back
                          # again counts in but "learned" does not: say how many they are.
                          FIRST_ABOVE: f"{np.median(m['first_above'][passed]):,.0f} ("
                          f"{int(passed.sum())} of {len(passed)} pass)" if passed.any() else "never"})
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
    labels = [_point_label(r) for r in done]
    ax.set_yticks(range(len(done)), labels, fontsize=7)
    ax.axvline(LEARNED_RETURN, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("test return at the end of the budget (dm_control's swing-up reward)", fontsize=8)
    ax.invert_yaxis()
    fig.tight_layout()
    return fig


def _changes_text(row: BridgeRow) -> str:
    """A point's changes as prose names them (`change_name`), not by their config names;
    at the Table 4.1 end without "Table 4.1's", which the row's end already says."""
    names = [change_name(c) for c in row.changes]
    if row.side != "stock":
        names = [n.removeprefix("Table 4.1's ") for n in names]
    return " and ".join(names)


def _point_label(row: BridgeRow) -> str:
    if row.change:
        return ("stock + " if row.side == "stock" else "Table 4.1 - ") + _changes_text(row)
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
    fig.tight_layout()
    # Below both panels: inside the left one it covered the stock end's curve.
    fig.legend(*left.get_legend_handles_labels(), loc="upper center", ncol=2, fontsize=7,
               frameon=False, bbox_to_anchor=(0.5, 0.0))
    return fig


def _l2_pairs(rows: list[BridgeRow], change: str):
    """(end's name, point with `change`'s value, point without it) at each end where both
    have run: the Table 4.1 end against its point with `change` undone, the stock end's
    point with `change` added against the stock end."""
    for side, with_it, without in (("thesis", None, change), ("stock", change, None)):
        a = next((r for r in rows if r.side == side and r.change == with_it and r.result), None)
        b = next((r for r in rows if r.side == side and r.change == without and r.result), None)
        if a is not None and b is not None:
            yield ("the Table 4.1 end" if side == "thesis" else "the stock end"), a, b


def _final_q(row: BridgeRow) -> float:
    return float(critic_estimates(row.result)[1][-1])


def _final_return(row: BridgeRow) -> float:
    return float(np.median(trial_returns(row.result)[:, -1]))


def critic_l2_table(rows: list[BridgeRow], change: str = "critic_l2"):
    """At each end where both points have run: the critic's median mean estimate at the
    end of the budget, and the median final test return, with `change` and without it."""
    import pandas as pd

    table = [{"end": end, "critic's mean Q, with": f"{_final_q(a):.1f}",
              "critic's mean Q, without": f"{_final_q(b):.1f}",
              "median final return, with": whole(_final_return(a)),
              "median final return, without": whole(_final_return(b))}
             for end, a, b in _l2_pairs(rows, change)]
    return pd.DataFrame(table, columns=["end", "critic's mean Q, with", "critic's mean Q, without",
                                        "median final return, with",
                                        "median final return, without"]).set_index("end")


def critic_l2_finding(rows: list[BridgeRow], change: str = "critic_l2") -> str:
    """Which way `change` moves the critic's estimate at the end of the budget and the
    median final return, at each end where both points have run (`critic_l2_table`)."""
    def way(with_it, without):
        return "lower" if with_it < without else "higher" if with_it > without else "the same"

    found = [(end, way(_final_q(a), _final_q(b)), way(_final_return(a), _final_return(b)))
             for end, a, b in _l2_pairs(rows, change)]
    if not found:
        return ""
    name = change_name(change)
    if len({(q, r) for _, q, r in found}) == 1:  # the same at every end: one sentence
        ends = "both ends" if len(found) == 2 else found[0][0]
        found = [(ends, found[0][1], found[0][2])]

    def than(how):
        return f"{how} with {name} {'as' if how == 'the same' else 'than'} without it"

    return " ".join(
        f"At {end}, the critic's median mean estimate at the end of the budget is {than(q)}"
        + (", and so is the median final return." if q == r
           else f", while the median final return is {r}.")
        for end, q, r in found)
