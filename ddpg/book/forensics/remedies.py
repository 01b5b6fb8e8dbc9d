"""A remedy over a whole run: the same trials of a sparse-reward experiment with and without
a change to the agent, compared trial by trial at the end of the budget.

Trials of one profile share their seeds across experiments, so trial 3 of the remedied
experiment starts where trial 3 of the thesis's does and the two differ by the change
alone. On the sparse reward an actor at rest (a = 0) from the hanging start never enters
the upright band and pays no action cost: it scores exactly 0. A return above 0 is then an
actor that earns more at the goal than its actions cost, which is what "reaching the goal"
means here.
"""
from __future__ import annotations

import numpy as np

from ddpg.book.measures import (SPARSE_REST_RETURN as REST_RETURN, final_outcomes, pinned,
                                run_start, trial_returns, unchanged_over_later_half,
                                upright_band_steps)
from ddpg.book.results import Shown


def shared_trials(before: Shown, after: Shown) -> tuple[int, ...]:
    """The trials both results store, in order: runs from the same seeds. Empty when the
    two come from different profiles (another profile's seeds, steps or evaluations)."""
    if before.profile != after.profile:
        return ()
    return tuple(t for t in before.result.trials if t in after.result.trials)


def later_half_above_rest(result, since: float = 0.5) -> np.ndarray:
    """Per trial, the share of its evaluations from `since` of the budget on whose mean
    test return is above an actor at rest's (the last evaluation always counts)."""
    steps = np.asarray(result.eval_steps)
    late = steps >= since * result.experiment.run.total_steps
    late[-1] = True
    return (trial_returns(result)[:, late] > REST_RETURN).mean(axis=1)


def trial_facts(result, trials) -> dict:
    """Of the named trials of `result`: pinned on the last test episode; above rest at the
    last evaluation, and since which step each of those has been without a break; above it
    at any evaluation, and at every one of the later half; swung up and balanced at the
    end; the last episode's median steps in the upright band; the median last test return;
    and the trials whose test episodes stayed the same to the bit over the later half."""
    rows = [result.trials.index(t) for t in trials]
    returns = trial_returns(result)[rows]
    above = returns > REST_RETURN
    outcomes = final_outcomes(result)
    return {"pinned": int(pinned(result)[rows].sum()),
            "since": run_start(above[above[:, -1]], result.eval_steps).tolist(),
            "above": int(above[:, -1].sum()),
            "ever": int(above.any(axis=1).sum()),
            "holds": int((later_half_above_rest(result)[rows] == 1.0).sum()),
            "swung": int(outcomes["swings_up"][rows].sum()),
            "balanced": int(outcomes["balances"][rows].sum()),
            "band": float(np.median(upright_band_steps(result)[rows])),
            "return": float(np.median(returns[:, -1])),
            "still": int(unchanged_over_later_half(result)[rows].sum())}


def _check_comparable(before: Shown, after: Shown) -> None:
    for label, shown in (("before", before), ("after", after)):
        reward = shown.result.experiment.task.reward
        if reward != "sparse":
            raise ValueError(f"{label}: a result of the sparse reward, whose actor at rest "
                             f"scores {REST_RETURN:g}; got reward {reward!r}")
    if before.result.experiment.task != after.result.experiment.task:
        raise ValueError("after: the same task as before (the remedy changes the agent alone)")


def one_processor(before: Shown, after: Shown, trials) -> bool:
    """Whether the named trials of both results ran on one known processor model: only then
    do two runs from one seed agree to the bit up to the change (float rounding differs
    between models, so runs on two of them part after a few updates)."""
    models = before.result.processors(trials) | after.result.processors(trials)
    return len(models) == 1 and None not in models


def _since(steps: list[int]) -> str:
    """Since when the trials above rest at the end have been above it, as a clause."""
    if not steps:
        return ""
    said = [f"{s:,}" for s in steps]
    listed = said[0] if len(said) == 1 else ", ".join(said[:-1]) + " and " + said[-1]
    return f", without a break since {listed} steps"


def _verb(count: int, verb: str) -> str:
    return verb + "s" if count == 1 else verb


def whole_run_rows(before: Shown, after: Shown, labels: tuple[str, str]) -> list[dict]:
    """The trials both results store, counted for each (labels: before's, after's): pinned,
    above rest at the last evaluation, at some evaluation and at every one of the later
    half, swung up and balanced in the last test, its median steps in the band, the median
    last test return, and the trials whose tests stayed the same over the later half."""
    _check_comparable(before, after)
    trials = shared_trials(before, after)
    if not trials:
        return []
    n = len(trials)
    rows = []
    for label, shown in zip(labels, (before, after)):
        f = trial_facts(shown.result, trials)
        rows.append({"agent": label, "trials": str(n), "pinned at a rail": f"{f['pinned']}/{n}",
                     f"above {REST_RETURN:g} at the end": f"{f['above']}/{n}",
                     f"above {REST_RETURN:g} at some test": f"{f['ever']}/{n}",
                     "above it through the later half": f"{f['holds']}/{n}",
                     "swing up": f"{f['swung']}/{n}", "balance": f"{f['balanced']}/{n}",
                     "band steps, last test (median)": f"{f['band']:.0f}",
                     "last test return (median)": f"{f['return']:.1f}",
                     "unchanged over the later half": f"{f['still']}/{n}"})
    return rows


def whole_run_sentence(before: Shown, after: Shown, change: str) -> str:
    """Which trials `whole_run_rows` compares, and what the counts say of the goal with
    `change` (`after`) against without it (`before`). A count over fewer trials than the
    profile declares says it is provisional."""
    _check_comparable(before, after)
    trials = shared_trials(before, after)
    if not trials:
        return (f"The comparison waits for results of one profile: without {change} the page "
                f"shows the {before.profile} profile's, with it the {after.profile} profile's.")
    a, b = trial_facts(after.result, trials), trial_facts(before.result, trials)
    n, steps = len(trials), after.result.experiment.run.total_steps
    declared = min(after.result.trials_declared, before.result.trials_declared)
    same_runs = one_processor(before, after, trials)
    text = (f"The {n} trials both store ran {steps:,} steps from the same seeds"
            + (" on one processor model." if same_runs else
               ", though not all on one processor model. Float rounding differs between "
               "models, so such runs differ by more than the change."))
    if n < declared:
        text += f" They are {n} of {declared} so far: the count is provisional."
    cause = ("From the same seeds, the change alone makes that difference in these trials."
             if same_runs else "The runs are from the same seeds but on different processor "
             "models, so the difference is not the change's alone.")
    return text + " " + _verdict(a, b, n, steps, change, cause)


def _verdict(a: dict, b: dict, n: int, steps: int, change: str, cause: str) -> str:
    """What the counts say, by two of them: the trials above rest at the last evaluation
    (they reach the goal by the end) and, of those, the ones above it at every evaluation of
    the later half (they hold it). The change helps only where it raises one count and
    lowers neither; where the two part, the sentence says so instead of picking one."""
    more = a["above"] > b["above"] or a["holds"] > b["holds"]
    fewer = a["above"] < b["above"] or a["holds"] < b["holds"]
    counts = (f"With {change}, {a['above']} of the {n} {_verb(a['above'], 'end')} above an "
              f"actor at rest's return at the last evaluation, against {b['above']} without. "
              f"{a['holds']} {_verb(a['holds'], 'stay')} above it through the later half, "
              f"against {b['holds']}.")
    if more and not fewer:
        return f"{counts} {cause}"
    if more:
        return f"{counts} The two counts part, so the change does not help on both."
    if a["above"]:
        return ("The change does not make more of them end above an actor at rest's return "
                "or hold the goal.")
    if a["ever"]:
        return (f"With {change}, {a['ever']} of the {n} {_verb(a['ever'], 'find')} the goal "
                f"at some evaluation, yet none scores above an actor at rest at the last one: "
                f"finding the goal is not enough to keep it there.")
    # Why none found it, as far as the counts say: pinned at a rail, or free of the rail and
    # still short of the narrow band the sparse reward pays in (read off the data, since the
    # change may or may not be one that frees the actor).
    if a["pinned"] == n:
        why = f"all {n} end pinned at a rail"
    elif a["pinned"]:
        why = (f"{a['pinned']} {_verb(a['pinned'], 'end')} pinned at a rail, and the others "
               f"have yet to reach a reward paid only in a narrow band around the upright pole")
    else:
        why = ("none ends pinned at a rail, but the reward is paid only in a narrow band "
               "around the upright pole, which the actor has yet to reach")
    return f"With {change}, none of the {n} finds the goal in {steps:,} steps: {why}."
