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


def whole_run_sentence(before: Shown, after: Shown, change: str) -> str:
    """How the trials that both results store fared over the whole budget with `change`
    (`after`) and without it (`before`, in brackets), and what that says of the goal. A
    count over fewer trials than the profile declares says it is provisional."""
    _check_comparable(before, after)
    trials = shared_trials(before, after)
    if not trials:
        return (f"The comparison waits for results of one profile: without {change} the page "
                f"shows the {before.profile} profile's, with it the {after.profile} profile's.")
    a, b = trial_facts(after.result, trials), trial_facts(before.result, trials)
    n, steps = len(trials), after.result.experiment.run.total_steps
    length = after.result.test_trajectories.shape[2]  # the stored test episode's steps
    declared = min(after.result.trials_declared, before.result.trials_declared)
    same_runs = one_processor(before, after, trials)
    seeds = ("from the same seeds on one processor model" if same_runs else
             "from the same seeds, though not all on one processor model (float rounding "
             "differs between models and makes runs of one seed part, so they differ by more "
             "than the change)")
    stored = f"the {n} trials that both store, {seeds}" + (
        "" if n >= declared else f" ({n} of {declared} so far: provisional)")
    text = (f"Over the whole budget of {steps:,} steps, {stored}, with {change} (without it "
            f"in brackets): {a['pinned']} end pinned ({b['pinned']}); {a['above']} score "
            f"above {REST_RETURN:g}, what an actor at rest scores, at the last evaluation"
            f"{_since(a['since'])} ({b['above']}), {a['ever']} at some evaluation "
            f"({b['ever']}) and {a['holds']} at every evaluation of the later half "
            f"({b['holds']}); {a['swung']} swing the pole up in the last test episode "
            f"({b['swung']}) and {a['balanced']} balance it there ({b['balanced']}); that "
            f"episode spends a median of {a['band']:.0f} of its {length:,} steps in the upright "
            f"band ({b['band']:.0f}); the median last test return is {a['return']:.1f} "
            f"({b['return']:.1f}); and {a['still']} trials' test episodes were the same to the "
            f"bit over the later half ({b['still']}).")
    cause = ("from the same seeds, the change alone makes that difference in these trials"
             if same_runs else "from the same seeds, but on different processor models, so "
             "not by the change alone")
    return text + " " + _verdict(a, b, n, steps, change, cause)


def _verdict(a: dict, b: dict, n: int, steps: int, change: str, cause: str) -> str:
    """What the counts say, by two of them: the trials above rest at the last evaluation
    (they reach the goal by the end) and, of those, the ones above it at every evaluation of
    the later half (they hold it). The change helps only where it raises one count and
    lowers neither; where the two part, the sentence says so instead of picking one."""
    more = a["above"] > b["above"] or a["holds"] > b["holds"]
    fewer = a["above"] < b["above"] or a["holds"] < b["holds"]
    if more and not fewer:
        return (f"So with {change}, {a['above']} of the {n} {_verb(a['above'], 'end')} above "
                f"an actor at rest's return at the last evaluation, against {b['above']} "
                f"without, and {a['holds']} of them {_verb(a['holds'], 'hold')} the goal "
                f"through the later half, against {b['holds']}: {cause}.")
    if more:
        return (f"So with {change}, the two counts part: {a['above']} of the {n} "
                f"{_verb(a['above'], 'end')} above an actor at rest's return at the last "
                f"evaluation against {b['above']} without, and {a['holds']} "
                f"{_verb(a['holds'], 'hold')} the goal through the later half against "
                f"{b['holds']}: the change does not help on both.")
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
