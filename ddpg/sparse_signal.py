"""The one signal that could pull a pinned actor off the rail under the sparse reward,
beside the critic's own error.

The sparse reward r = k (|s1| < threshold) - c a^2 pays nothing off the upright band but
the action cost. For an actor at full force one way that never reaches the band, the true
value of full force at a state and the value of rest there differ by the immediate cost
alone, c: both lead on to the same policy and to no reward of the band. So the critic,
whose action slope is all the actor follows (Algorithm 2, line 11), must rank actions that
differ in value by c. Its error is measured in training: the mean squared TD error of
every update (y - Q(s, a) on the minibatch, without the weight decay), stored per chunk.
Set beside each other, the two say whether the critic's values are fine enough to carry
the signal; they do not say what the critic ranked, which only the critic would show, and
the final critic is not stored (`ddpg.outputs.NETWORKS`).
"""
from __future__ import annotations

import warnings

import numpy as np

from ddpg import measures
from ddpg.store import ExperimentResult
from tasks.rewards import reward_parameters

TD_LOSS = "metric_critic_loss"  # DDPG's per-chunk mean of (y - Q)^2 over its updates


def action_cost(result: ExperimentResult) -> float:
    """The sparse reward's c in -c a^2: its own parameter, as the result trained with it."""
    task = result.experiment.task
    if task.reward != "sparse":
        raise ValueError(f"action_cost: {result.experiment.name} has reward {task.reward!r}; "
                         "allowed: 'sparse'")
    return float({**reward_parameters("sparse"), **task.reward_params}["action_cost"])


def td_error_rms(result: ExperimentResult, since: float = 0.5) -> np.ndarray:
    """Per trial, the root mean square of the critic's TD error over the updates of the
    training chunks that end at `since` of the budget or later (nan for a trial with no
    update there, as in a run shorter than its warm-up). Chunks are of equal length, so the
    mean of their means is the mean over their updates."""
    if TD_LOSS not in result.metrics:
        raise ValueError(f"td_error_rms: {result.experiment.name} stores no {TD_LOSS!r} "
                         "(a DDPG critic's TD loss); its metrics are "
                         f"{sorted(k for k in result.metrics if k.startswith('metric_'))}")
    loss = np.asarray(result.metrics[TD_LOSS], float)  # (trials, chunks)
    chunk_ends = np.asarray(result.eval_steps)[1:loss.shape[1] + 1]
    late = chunk_ends >= since * result.experiment.run.total_steps
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # every late chunk in the warm-up
        return np.sqrt(np.nanmean(loss[:, late], axis=1)) if late.any() \
            else np.full(len(loss), np.nan)


def signal_sentence(results: dict[str, ExperimentResult], since: float = 0.5) -> str:
    """For each sparse setting (label -> result), the critics' median root-mean-square TD
    error over the later part of training, over all its trials and over those that end
    pinned (`measures.pinned`), as multiples of the action cost that separates full force
    from rest: a sentence. The settings must share c; trials with no update measured there
    are left out."""
    costs = {action_cost(r) for r in results.values()}
    if len(costs) != 1:
        raise ValueError(f"results: the settings' action costs differ ({sorted(costs)}); "
                         "give settings of one cost")
    cost = costs.pop()
    parts = []
    for label, result in results.items():
        rms, pinned = td_error_rms(result, since), measures.pinned(result)
        measured = np.isfinite(rms)
        if not measured.any():
            continue
        part = (f"{label}, {np.median(rms[measured]):.3f} over its {int(measured.sum())} "
                f"trial{'' if measured.sum() == 1 else 's'} "
                f"({np.median(rms[measured]) / cost:.1f} times c)")
        if (measured & pinned).any():
            part += (f" and {np.median(rms[measured & pinned]):.3f} over the "
                     f"{int((measured & pinned).sum())} pinned")
        parts.append(part)
    opening = (f"Off the band this reward pays only the action cost: for an actor pinned at "
               f"full force that never reaches the band, full force and rest differ in value "
               f"by c = {cost:g} at every state, and that difference is all its critic has "
               f"to rank them by.")
    if not parts:
        return (opening + " No trial of these settings has a TD error measured after "
                f"{since:.0%} of its budget, so there is nothing to set beside it.")
    return (opening + f" The critics' root-mean-square TD error over the updates after "
            f"{since:.0%} of the budget, median: " + "; ".join(parts) + ". Where that error "
            "is larger than c, the critic misses its own targets by more than the one "
            "difference that favours rest over full force: a likely reason why the actors "
            "do not come back from the rail, though not a measurement of it (only the "
            "critic's ranking at the pinned states would show that, and the final critic is "
            "not stored), and one that does not tell the pinned trials from the others "
            "where their errors are alike.")
