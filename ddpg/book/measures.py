"""Outcome measures of a result: test returns per trial, and whether a test episode
swings the pole up and balances it (read from the named fields of its trajectory)."""
from __future__ import annotations

import dataclasses

import numpy as np

from ddpg.book.tables import agree, whole
from ddpg.book.significance import rank_sum_p
from ddpg.experiments.store import ExperimentResult
from ddpg.training.result import TRAJECTORY_FIELDS
from tasks import cartpole_dm
from tasks.config import TaskConfig
from tasks.rewards import reward_parameters

ANGLE = TRAJECTORY_FIELDS.index("pole_angle_over_pi")
ACTION = TRAJECTORY_FIELDS.index("action")
# The sparse reward's return of an actor at rest (a = 0) from the hanging start: no action
# cost, and never in the upright band. Only an actor that reaches the goal scores above it.
SPARSE_REST_RETURN = 0.0


def trial_returns(result: ExperimentResult) -> np.ndarray:
    """(trials, evaluations): each evaluation's test return, averaged over its episodes."""
    return result.test_returns.mean(axis=-1)


UPRIGHT = 0.1  # |s1 / pi| below this (18 degrees) counts as upright


def balances(trajectory: np.ndarray, tail: float = 0.25) -> bool:
    """Whether a test trajectory (steps, [a, s0, s1/pi]) keeps the pole upright over its
    last `tail` fraction."""
    last = trajectory[int(len(trajectory) * (1 - tail)):, ANGLE]
    return bool(np.all(np.abs(last) < UPRIGHT))


def swings_up(trajectory: np.ndarray) -> bool:
    """Whether the pole is upright at some step of a test trajectory."""
    return bool(np.any(np.abs(trajectory[:, ANGLE]) < UPRIGHT))


BOTTOM = 0.9  # |s1 / pi| above this (within 18 degrees of hanging) counts as down


def turns_over_top(trajectory: np.ndarray) -> int:
    """How many times the pole of a test trajectory (steps, [a, s0, s1/pi]) went over the
    top and came down the other side: a full turn. Read at the steps near hanging only,
    where the unwrapped angle sits near an odd multiple of pi that counts the turns made so
    far; a swing that falls back the way it came, a pole balanced upright and jitter at the
    bottom all leave that count as it was. The stored angle is wrapped to [-1, 1); the pole
    turns far less than pi between two control steps, so unwrapping it is exact."""
    return turns(trajectory[:, ANGLE])


def turns(angle_over_pi) -> int:
    """`turns_over_top` of a pole angle over an episode's steps, in units of pi (wrapped to
    [-1, 1), 0 upright)."""
    angle = np.asarray(angle_over_pi, float)
    unwrapped = np.unwrap(np.pi * angle)
    down = np.abs(angle) > BOTTOM
    made = np.round((unwrapped[down] / np.pi - 1.0) / 2.0)  # turns made, at each step down
    return int(np.abs(np.diff(made)).sum())


def upright_band(result: ExperimentResult) -> float:
    """The |s1| (radians) below which a sparse reward pays k: its own `threshold`."""
    task = result.experiment.task
    if task.reward != "sparse":
        raise ValueError(f"upright_band: {result.experiment.name} has reward "
                         f"{task.reward!r}; allowed: 'sparse'")
    return float({**reward_parameters("sparse"), **task.reward_params}["threshold"])


def upright_band_steps(result: ExperimentResult) -> np.ndarray:
    """Per trial, the steps of its last stored test episode with the pole inside its sparse
    reward's upright band (|s1| < threshold, the reward's own parameter): what that reward
    pays k for. It compares sparse rewards of different k in the same units, which the
    return divided by k does not: the action cost (0.03 a^2 a step) is not scaled by k, so
    an actor pinned at a rail, which never reaches the band, scores -30 whatever k is,
    -7.5 "per k" at k = 4 against -30 at k = 1."""
    return band_steps_over_training(result)[:, -1]


def band_steps_over_training(result: ExperimentResult) -> np.ndarray:
    """(trials, kept evaluations): `upright_band_steps` at each kept evaluation (the steps
    `trajectory_steps` gives), so that a figure can draw what the sparse rules compare."""
    angle = result.test_trajectories[..., ANGLE].astype(float) * np.pi
    return (np.abs(angle) < upright_band(result)).sum(axis=-1)


BAND_FOUND = 0.8  # a run "finds the band" when this share of its trials enters it at the end


def finds_band(result: ExperimentResult) -> bool:
    """Whether at least BAND_FOUND of a sparse result's trials enter the upright band at
    their last test: the goal is found, so what a larger k or a longer warm-up could add
    is not finding it."""
    return bool(np.mean(upright_band_steps(result) > 0) >= BAND_FOUND)


def band_entries(results) -> tuple[int, int]:
    """Over the trials of several sparse results: how many enter the upright band at their
    last test (`upright_band_steps` above 0), and how many trials there are."""
    entered = [upright_band_steps(r) > 0 for r in results]
    return int(sum(e.sum() for e in entered)), sum(len(e) for e in entered)


def final_outcomes(result: ExperimentResult) -> dict:
    """Per trial, at the last evaluation: return, swung up, balanced."""
    final = result.test_trajectories[:, -1]  # (trials, steps, 3), the first test episode
    return {"return": trial_returns(result)[:, -1],
            "swings_up": np.array([swings_up(t) for t in final]),
            "balances": np.array([balances(t) for t in final])}


def reward_offset(result: ExperimentResult) -> float:
    """What the task's constant reward shift adds to every test return: shift x episode
    length, exactly, since every episode runs the task's full length."""
    task = result.experiment.task
    return float(task.reward_params.get("shift", 0.0)) * task.episode_length


def unshifted_final_returns(result: ExperimentResult) -> np.ndarray:
    """Per trial, the last evaluation's return with the reward's shift taken out
    (`reward_offset`), on the scale of the same reward unshifted."""
    return final_outcomes(result)["return"] - reward_offset(result)


@dataclasses.dataclass(frozen=True)
class FinalComparison:
    """Two experiments' last-evaluation returns per trial, each with its reward's shift
    taken out (`unshifted_final_returns`), so on one scale, and how surely they differ: the
    exact rank-sum p-value (`significance.rank_sum_p`). It decides nothing; the claims'
    rules do, and report it beside."""
    variant: np.ndarray
    reference: np.ndarray

    @property
    def p(self) -> float:
        return rank_sum_p(self.variant, self.reference)

    def test_text(self) -> str:
        """The p-value and the trials it rests on, as the book prints them."""
        return f"rank-sum p = {self.p:.2g}, {len(self.variant)} vs {len(self.reference)} trials"

    def medians_text(self) -> str:
        """Both medians, the variant's first, with the test beside them."""
        return (f"median {whole(np.median(self.variant))} vs {whole(np.median(self.reference))} "
                f"({self.test_text()})")


def compare_final_returns(variant: ExperimentResult, reference: ExperimentResult) -> FinalComparison:
    """`variant`'s final returns beside `reference`'s, on one scale (`FinalComparison`)."""
    return FinalComparison(unshifted_final_returns(variant), unshifted_final_returns(reference))


def late_evaluations(result: ExperimentResult, since: float = 0.5) -> np.ndarray:
    """The indices into `trajectory_steps` of the kept evaluations from `since` of the
    budget on; the last evaluation always counts (a result shorter than its budget)."""
    steps = np.asarray(result.trajectory_steps)
    late = steps >= since * result.experiment.run.total_steps
    late[-1] = True
    return np.flatnonzero(late)


def trajectory_spacing(result: ExperimentResult) -> int | None:
    """How many steps apart a test episode's trajectory is kept (the median gap), or None
    where only one is kept (a smoke run may keep just the last)."""
    gaps = np.diff(np.asarray(result.trajectory_steps))
    return int(np.median(gaps)) if len(gaps) else None


def late_balance_share(result: ExperimentResult, since: float = 0.5) -> np.ndarray:
    """Per trial, the share of its stored test episodes from `since` of training on (the
    evaluations `late_evaluations` gives) that balance. One last evaluation is a single
    episode; a policy that keeps changing late in training can balance in it and fall in
    the next, which this share shows."""
    return _balances_at(result, late_evaluations(result, since)).mean(axis=1)


def late_balanced_counts(result: ExperimentResult, since: float = 0.5) -> list[tuple[int, int]]:
    """(step, trials that balance) at each kept evaluation from `since` of the budget on."""
    late = late_evaluations(result, since)
    counts = _balances_at(result, late).sum(axis=0)
    return [(int(step), int(n)) for step, n in zip(np.asarray(result.trajectory_steps)[late], counts)]


def _balances_at(result: ExperimentResult, kept: np.ndarray) -> np.ndarray:
    """(trials, len(kept)): whether each trial's stored test episode at each of the kept
    evaluations `kept` (indices into `trajectory_steps`) balances."""
    return np.array([[balances(t) for t in trial] for trial in result.test_trajectories[:, kept]],
                    dtype=bool)


def as_of(result: ExperimentResult, kept: int) -> ExperimentResult:
    """The result as it stood at one of its kept evaluations (an index into
    `trajectory_steps`): the evaluations after it cut off, so that every measure that
    reads "the last evaluation" reads that one. The stored arrays are not copied."""
    kept = range(len(result.trajectory_steps))[kept]  # a negative index counts from the end
    step = result.trajectory_steps[kept]
    evaluations = int(np.searchsorted(result.eval_steps, step, side="right"))
    metrics = dict(result.metrics,
                   eval_steps=result.eval_steps[:evaluations],
                   test_returns=result.test_returns[:, :evaluations],
                   test_trajectories=result.test_trajectories[:, :kept + 1])
    if "trajectory_steps" in result.metrics:
        metrics["trajectory_steps"] = result.metrics["trajectory_steps"][:kept + 1]
    return dataclasses.replace(result, metrics=metrics)


def action_change(result: ExperimentResult, evaluation: int = -1) -> np.ndarray:
    """Per trial, the mean |a_t - a_(t-1)| over the first test episode at one of the kept
    evaluations (the last by default). Actions lie in [-1, 1]: near 0 is smooth control,
    near 2 a force switched from rail to rail at every step."""
    actions = result.test_trajectories[:, evaluation, :, ACTION]
    return np.abs(np.diff(actions, axis=-1)).mean(axis=-1)


FULL_FORCE = 0.99  # |a| at or above this pushes the cart at (nearly) the motor's full force
PINNED = 0.95      # a test episode at full force at this share of its steps or more


def full_force_share(result: ExperimentResult, evaluation: int = -1,
                     full_force: float = FULL_FORCE) -> np.ndarray:
    """Per trial, the share of the first test episode's steps (at one of the kept
    evaluations, the last by default) whose action is at full force in the episode's
    commoner direction: a >= full_force, or a <= -full_force. A share near 1 is an actor
    whose output sits at one bound of its tanh whatever the pole does, pushing the cart
    against one rail; there the tanh's gradient is small or exactly zero
    (`ddpg.book.forensics.saturation` measures which). A force switched from rail to rail counts only in its commoner direction."""
    return one_way_share(result.test_trajectories[:, evaluation, :, ACTION], full_force)


def one_way_share(actions, full_force: float = FULL_FORCE) -> np.ndarray:
    """Over the last axis of `actions` (an episode's steps), the share at full force in the
    commoner direction; `full_force_share` on any array of actions."""
    actions = np.asarray(actions)
    return np.maximum((actions >= full_force).mean(axis=-1),
                      (actions <= -full_force).mean(axis=-1))


def constant_push_returns(task: TaskConfig, starts: int = 10) -> np.ndarray:
    """(2, starts): the return of one episode that pushes at full force one way throughout,
    whatever the pole does (a = +1 in the first row, -1 in the second), from the hanging
    starts of dm_control seeds 0 to starts - 1. This is what an actor pinned at a rail
    scores: a final return near it says the actor learned nothing past the push. Kept per
    task and count, since several pages ask for it and each call runs 2 x starts episodes."""
    key = (repr(task), starts)
    if key not in _PUSH_RETURNS:
        _PUSH_RETURNS[key] = _push_returns(task, starts)
    return _PUSH_RETURNS[key].copy()


_PUSH_RETURNS: dict = {}


def _push_returns(task: TaskConfig, starts: int) -> np.ndarray:
    return np.array([[cartpole_dm.episode_record(task, lambda _, a=a: np.array([a]), seed)[2]
                      for seed in range(starts)] for a in (1.0, -1.0)])


def within_push_range(push: np.ndarray, named: list[tuple[str, ExperimentResult]]) -> list[str]:
    """The labels of the named results whose median final return, in whole units as the
    tables show it, lies in the range of the constant push's returns (`push`, from
    `constant_push_returns`), rounded outward to whole units."""
    low, high = np.floor(np.min(push)), np.ceil(np.max(push))
    return [label for label, result in named
            if low <= round(float(np.median(final_outcomes(result)["return"]))) <= high]


def pinned(result: ExperimentResult, evaluation: int = -1,
           full_force: float = FULL_FORCE) -> np.ndarray:
    """Per trial, whether its test episode pushes at full force one way for at least
    PINNED of its steps."""
    return full_force_share(result, evaluation, full_force) >= PINNED


def pinned_over_training(result: ExperimentResult) -> np.ndarray:
    """(trials, kept evaluations): whether each trial's stored test episode at each kept
    evaluation (`trajectory_steps`) is pinned."""
    return np.stack([pinned(result, k) for k in range(len(result.trajectory_steps))], axis=1)


def stays_pinned(result: ExperimentResult) -> tuple[int, int]:
    """(stayed, pinned): of the test episodes pinned at a kept evaluation that has a next
    one, how many were pinned again at the next. Near all of them is an actor that, once
    at one bound of its tanh, does not come back."""
    over = pinned_over_training(result)
    before, after = over[:, :-1], over[:, 1:]
    return int((before & after).sum()), int(before.sum())


def unchanged_since(result: ExperimentResult) -> np.ndarray:
    """Per trial, the step of the first evaluation from which every later one's test
    returns (all its episodes, from the same starts each time) equal the last one's to the
    bit: since then the policy has acted exactly the same on its test episodes, either
    because its parameters did not move or because only saturated outputs did. The last
    evaluation's step where the one before it differs."""
    returns = result.test_returns
    same = (returns == returns[:, -1:]).all(axis=-1)  # (trials, evaluations)
    return run_start(same, result.eval_steps)


def run_start(mask: np.ndarray, steps) -> np.ndarray:
    """Per row of a (rows, evaluations) mask whose last entry is True, the step of the
    first evaluation of the run of Trues that ends at the last one."""
    if not mask[:, -1].all():
        raise ValueError("mask: every row must end in True (a run that reaches the last "
                         "evaluation)")
    first = mask.shape[1] - np.argmin(mask[:, ::-1], axis=1)
    first[mask.all(axis=1)] = 0
    return np.asarray(steps)[first]


def unchanged_over_later_half(result: ExperimentResult, since: float = 0.5) -> np.ndarray:
    """Per trial, whether its test episodes stayed the same to the bit from `since` of the
    budget on (`unchanged_since`)."""
    return unchanged_since(result) <= since * result.experiment.run.total_steps


LATE_COLUMN = "later-half tests balanced"


def late_balance_text(result: ExperimentResult) -> str:
    """How many of all the trials' stored tests over the later half balance, as "40 of 60":
    a whole count (a median over trials can be "4.5 of 6"), where a share would hide how few
    tests it rests on."""
    late = _balances_at(result, late_evaluations(result))
    return f"{int(late.sum())} of {late.size}"


def outcome_rows(named: list[tuple[str, ExperimentResult]]) -> list[dict[str, str]]:
    """One row per (label, result) for a section's table: at the last evaluation how many
    trials swing up, balance and end pinned at a rail, the median final return, and over
    the later half how many of the trials' stored test episodes balance."""
    rows = []
    for label, result in named:
        o = final_outcomes(result)
        n = len(o["return"])
        rows.append({
            "run": label,
            "swing up": f"{int(o['swings_up'].sum())}/{n}",
            "balance at the end": f"{int(o['balances'].sum())}/{n}",
            LATE_COLUMN: late_balance_text(result),
            "pinned at a rail": f"{int(pinned(result).sum())}/{n}",
            "median final return": whole(float(np.median(o["return"]))),
        })
    return rows


def stays_pinned_phrase(stayed: int, was: int) -> str:
    """`measures.stays_pinned`'s (stayed, pinned) counts, one result's or summed over
    several, as a clause: how many pinned test episodes that had a later evaluation were
    followed by a pinned one."""
    if not was:
        return "no test episode with a later evaluation was pinned"
    return (f"{stayed} of the {was} pinned test episodes that had a later evaluation "
            f"({stayed / was:.0%}) were followed by a pinned one")


def stays_pinned_cases(stayed: int, was: int) -> str:
    """The same counts as "in ___" of a sentence: "42 of 45 cases", or, where no episode
    had a later one to follow it, a plain "no case" with the reason (not "0 of 0 cases")."""
    if not was:
        return "no case (no test episode with a later evaluation was pinned)"
    return f"{stayed} of {was} cases"


def pinned_threshold_rows(results: dict[str, ExperimentResult],
                          looser: tuple[float, ...] = (0.98, 0.95)) -> list[dict[str, str]]:
    """How much the counts of trials pinned at the last evaluation rest on where full force
    begins (FULL_FORCE): per result, its count at that bound and at each looser one. An
    actor whose tanh sits at 0.98-1.0 on every step is as stuck as one at 0.99-1.0."""
    rows = []
    for name, result in results.items():
        row = {"run": name}
        for bound in (FULL_FORCE, *looser):
            row[f"pinned from |a| ≥ {bound:g}"] = (f"{int(pinned(result, full_force=bound).sum())}"
                                                  f"/{len(result.trials)}")
        rows.append(row)
    return rows


def pinned_sentence(result: ExperimentResult) -> str:
    """How a result's trials were pinned at full force one way, as a clause: at the last
    evaluation, at any stored one, and whether a pinned episode was followed by another."""
    ever = pinned_over_training(result).any(axis=1)
    n = len(ever)
    if not ever.any():
        return (f"none of the {n} trials was pinned at full force one way at any stored "
                "evaluation")
    k = int(ever.sum())
    return (f"{int(pinned(result).sum())} of {n} trials ended with the actor pinned at full "
            f"force one way and {k} {agree(k, 'was', 'were')} pinned at some stored "
            f"evaluation; " + stays_pinned_phrase(*stays_pinned(result)))
