"""Budgets from curves: where a pilot curve has stopped moving, by a stated rule.

The rule, applied to the median over trials of the test return at each evaluation:

1. the final level is the mean of the last `FINAL_EVALUATIONS` evaluations;
2. the tolerance is `TOLERANCE` of the curve's range (highest minus lowest median), and
   at least `MIN_TOLERANCE` (a flat curve has no range);
3. the curve has settled at the first evaluation from which every later median stays
   within the tolerance of the final level;
4. a curve is still moving if it settles only within its last `FINAL_EVALUATIONS`
   evaluations, or if the mean of its last `DRIFT_SHARE` of evaluations (at least
   `FINAL_EVALUATIONS`) differs from that of as many before them by more than half the
   tolerance (it is still rising or falling): it then says that the budget must be longer
   than the pilot, not what it is. The windows grow with the curve so that a slow steady
   rise is caught: with windows of three evaluations out of a hundred, a straight line
   from start to end would pass for settled at 89% of its length;
5. otherwise the budget is the settling step times `MARGIN`, rounded up to a multiple of
   `ROUND_TO`, at least the warm-up plus `ROUND_TO`, and at most `MAX_BUDGET` unless the
   curve itself shows that more is needed.

Below the rule: what the book reads off with it, from stored results only: the budgets of
the recorded setting's experiments, from the setting pilot's curve, and the checks on them.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ddpg.book.measures import trial_returns
from ddpg.book.tables import counted
from ddpg.experiments.loading import load_stored
from ddpg.experiments.registry import Registry
from ddpg.experiments.store import DamagedResult

FINAL_EVALUATIONS = 3
TOLERANCE = 0.1
MIN_TOLERANCE = 1.0
DRIFT_SHARE = 0.1
MARGIN = 1.25
ROUND_TO = 50_000
MAX_BUDGET = 1_000_000


@dataclasses.dataclass(frozen=True)
class Settling:
    """Where a curve stopped moving, and the budget the rule gives (None: still moving).

    `drift` is the mean of the last `window` evaluations' medians minus that of the
    `window` before them: what rule 4 compares with half the tolerance."""

    settled_step: int | None
    budget: int | None
    final_level: float
    tolerance: float
    drift: float
    window: int

    @property
    def still_moving(self) -> bool:
        return self.budget is None

    def phrase(self) -> str:
        """Where the curve stands, in short: "still moving at the end" or "settled by N
        steps"."""
        if self.still_moving:
            return "still moving at the end"
        return f"settled by {self.settled_step:,} steps"

    def state(self) -> str:
        """`phrase` with the numbers behind it: "still moving at the end (...)" or
        "settled by N steps (...)"."""
        if not self.still_moving:
            return f"{self.phrase()} (within {self.tolerance:.0f} of {self.final_level:.0f})"
        way = "above" if self.drift >= 0 else "below"
        return (f"{self.phrase()} (final level {self.final_level:.0f} +- "
                f"{self.tolerance:.0f}; its last {self.window} evaluations average "
                f"{abs(self.drift):.0f} {way} the {self.window} before them)")

    def sentence(self) -> str:
        if self.still_moving:
            return f"{self.state()}: the budget must exceed the pilot's"
        return f"{self.state()}; budget {self.budget:,}"


def settling(eval_steps, returns, warmup_steps: int = 0) -> Settling:
    """The rule above on `returns` (trials, evaluations) at `eval_steps` (evaluations,)."""
    steps = np.asarray(eval_steps)
    median = np.median(np.asarray(returns, float), axis=0)
    if len(median) <= FINAL_EVALUATIONS:
        raise ValueError(f"returns: need more than {FINAL_EVALUATIONS} evaluations, "
                         f"got {len(median)}")
    final = float(median[-FINAL_EVALUATIONS:].mean())
    tolerance = max(MIN_TOLERANCE, TOLERANCE * float(median.max() - median.min()))
    inside = np.abs(median - final) <= tolerance
    # The first index from which every later evaluation is inside the band.
    outside = np.flatnonzero(~inside)
    first = 0 if outside.size == 0 else int(outside[-1]) + 1
    window = max(FINAL_EVALUATIONS, math.ceil(DRIFT_SHARE * len(median)))
    last, before = median[-window:], median[-2 * window:-window]
    drift = float(last.mean() - before.mean()) if before.size else 0.0
    late = outside.size and first >= len(median) - FINAL_EVALUATIONS + 1
    if abs(drift) > tolerance / 2 or late:
        return Settling(None, None, final, tolerance, drift, window)
    settled = int(steps[first])
    budget = ROUND_TO * math.ceil(settled * MARGIN / ROUND_TO)
    budget = max(budget, ROUND_TO * math.ceil((warmup_steps + ROUND_TO) / ROUND_TO))
    return Settling(settled, min(budget, MAX_BUDGET), final, tolerance, drift, window)


def curve_columns(curve: Settling, steps_run: int) -> dict:
    """A curve's reading by the rule, as a table's columns: where it settled, its final
    level and band, its drift over the last window, and the budget it gives (more than
    the `steps_run` it ran, while it still moves)."""
    return {"settled by (steps)": "still moving" if curve.still_moving
            else f"{curve.settled_step:,}",
            "final level": f"{curve.final_level:.0f} +- {curve.tolerance:.0f}",
            "last window against the one before": f"{curve.drift:+.0f} over {curve.window} "
                                                  "evaluations",
            "the rule gives (steps)": f"more than {steps_run:,}" if curve.still_moving
            else f"{curve.budget:,}"}


def setting_pilot(registry: Registry, rows: list):
    """The pilot row (`ddpg.book.pilots.PilotRow`) of the recorded setting, when a setting
    is recorded and its pilot has run."""
    if registry.setting is None:
        return None
    row = next((r for r in rows if r.experiment.name == registry.setting.pilot), None)
    return None if row is None or row.result is None else row


def budget_returns(registry: Registry, row) -> np.ndarray:
    """The setting pilot's test returns (trials, evaluations) that its budgets are read
    off: those of its first `Setting.budget_trials` trials where the setting names a
    number, else all stored. Trials added later still show in its curve; they do not move
    a budget."""
    returns = trial_returns(row.result)
    count = registry.setting.budget_trials
    if count is None:
        return returns
    rows = [i for i, trial in enumerate(row.result.trials) if trial < count]
    if len(rows) < count:
        raise ValueError(f"setting: budget_trials: the budgets are read off trials 0-{count - 1} "
                         f"of {row.experiment.name}, but its stored trials are "
                         f"{list(row.result.trials)}")
    return returns[rows]


def _budget_curve(registry: Registry, row) -> Settling:
    """The setting pilot's curve as its budgets read it (`budget_returns`)."""
    return settling(row.result.eval_steps, budget_returns(registry, row),
                    row.experiment.agent.warmup_steps)


def setting_budgets(registry: Registry, rows: list) -> dict[str, int]:
    """The budget the rule gives each experiment of the recorded setting that runs on the
    setting pilot's own reward: where that pilot's median curve has stopped moving
    (`MAX_BUDGET` while it still moves; at least the experiment's own warm-up plus
    `ROUND_TO`, as the rule says). An experiment with a reward of its own (the sparse ones)
    has no pilot curve of its reward, so it is not in the answer. Empty while no setting
    is recorded or its pilot has no result."""
    row = setting_pilot(registry, rows)
    if row is None:
        return {}
    out = {}
    for name in registry.setting.experiments:
        e = registry.resolve(name, "full")
        if e.task.reward != row.experiment.task.reward:
            continue
        curve = settling(row.result.eval_steps, budget_returns(registry, row),
                         getattr(e.agent, "warmup_steps", 0))
        out[name] = MAX_BUDGET if curve.still_moving else curve.budget
    return out


def setting_budget_table(registry: Registry, rows: list):
    """The recorded setting's experiments by the budget the rule gives them, those on a
    reward of their own apart (they keep their declared budgets). Empty while no setting
    is recorded or its pilot has no result."""
    import pandas as pd

    wanted = setting_budgets(registry, rows)
    by_budget: dict[str, list[str]] = {}
    for name, budget in sorted(wanted.items(), key=lambda item: item[1]):
        by_budget.setdefault(f"{budget:,}", []).append(name)
    rest = [n for n in registry.setting.experiments if n not in wanted] if wanted else []
    if rest:
        by_budget["declared (a reward of their own)"] = rest
    table = [{"budget (steps per trial)": budget, "experiments": ", ".join(names)}
             for budget, names in by_budget.items()]
    return pd.DataFrame(table, columns=["budget (steps per trial)", "experiments"]) \
        .set_index("budget (steps per trial)")


def setting_budget_takeaway(registry: Registry, rows: list) -> str:
    """What the budget rule gives the recorded setting's experiments on the pilot's reward,
    in short; which experiments get which budget is `setting_budget_table`'s."""
    wanted = setting_budgets(registry, rows)
    if not wanted:
        return ""
    curve = _budget_curve(registry, setting_pilot(registry, rows))
    by_budget: dict[int, int] = {}
    for budget in wanted.values():
        by_budget[budget] = by_budget.get(budget, 0) + 1
    return (f"The chosen pilot's curve is {curve.phrase()}"
            + (", so the rule caps the budget at its most. " if curve.still_moving else ". ")
            + "The rule gives " + " and ".join(
                f"{budget:,} steps per trial to {counted(n, 'experiment')}"
                for budget, n in sorted(by_budget.items())) + " on the pilot's reward."
            + (" A longer budget would have to be shown to pay." if curve.still_moving else ""))


def setting_budget_sentence(registry: Registry, rows: list) -> str:
    """The rest of what the budget rule says of the recorded setting, as short sentences:
    which of the pilot's trials the budgets are read off, the experiments it gives no
    budget, and what all the pilot's trials stored now would give."""
    wanted = setting_budgets(registry, rows)
    if not wanted:
        return ""
    row = setting_pilot(registry, rows)
    count = registry.setting.budget_trials
    parts = []
    if count is not None:
        parts.append(f"The budgets are read off the median curve of the pilot's first {count} "
                     "trials. Those were the trials stored when the full runs began, and "
                     "experiments.yaml's setting fixes that count.")
    rest = [n for n in registry.setting.experiments if n not in wanted]
    if len(rest) == 1:
        parts.append("The 1 experiment on a reward of its own keeps its declared budget.")
    elif rest:
        parts.append(f"The {len(rest)} experiments on a reward of their own keep their declared "
                     "budgets.")
    return " ".join(parts + [_later_trials_sentence(registry, row)]).strip()


def _later_trials_sentence(registry: Registry, row) -> str:
    """What the rule reads off all the setting pilot's stored trials, where more are stored
    than the budgets were read from: a check on those budgets, which it leaves as they are."""
    count = registry.setting.budget_trials
    stored = len(row.result.trials)
    if count is None or stored <= count:
        return ""
    curve = settling(row.result.eval_steps, trial_returns(row.result),
                     row.experiment.agent.warmup_steps)
    gives = ("" if curve.still_moving
             else f", which gives {curve.budget:,} steps to the experiments on its reward "
                  "with its warm-up")
    return (f"Read off all {stored} of its trials stored now, the curve is "
            f"{curve.phrase()}{gives}. The budgets stay as read, since a budget "
            "moved after the production began would make every full result of the setting "
            "another config.")


def _stored(name: str, registry: Registry):
    """A stored full-profile result, or None where there is none or it is damaged."""
    try:
        return load_stored(name, "full", registry)
    except DamagedResult:
        return None


def reference_budget_sentence(registry: Registry, name: str = "baseline") -> str:
    """The budget rule read off the reference's own full-profile trials, as a check on the
    budget it was given from the pilot's (fewer) trials: empty while none is stored or the
    stored one is damaged. It changes no budget: a result of another budget would be
    another config."""
    stored = _stored(name, registry)
    if stored is None:
        return ""
    e = stored.experiment
    curve = settling(stored.eval_steps, trial_returns(stored), e.agent.warmup_steps)
    trials = (counted(len(stored.trials), "trial") if stored.complete
              else f"the {len(stored.trials)} of {stored.trials_declared} trials stored")
    title = e.title[0].lower() + e.title[1:] + ("," if "," in e.title else "")
    where = f"By the same rule, the full-profile curve ({trials}) of {title} is"
    if curve.still_moving:
        capped = ", the most the rule gives," if e.run.total_steps >= MAX_BUDGET else ""
        return (f"{where} still moving at the end. Its {e.run.total_steps:,} steps{capped} may "
                "be too few, and its final returns may understate what the setting reaches.")
    than = ("the same as" if curve.budget == e.run.total_steps
            else "more than" if curve.budget > e.run.total_steps else "fewer than")
    return (f"{where} settled by {curve.settled_step:,} steps. That gives {curve.budget:,} "
            f"steps: {than} the {e.run.total_steps:,} it ran.")


def budget_table(registry: Registry, rows: list, reference: str = "baseline"):
    """Every curve the rule reads in the chapter, by it: each pilot's (all trials stored),
    the setting pilot's as its budgets read it (`budget_returns`), and the reference's own
    full-profile curve, as a check."""
    import pandas as pd

    table = []

    def add(curve_name, result, returns, warmup):
        curve = settling(result.eval_steps, returns, warmup)
        table.append({"curve": curve_name, "trials": len(returns),
                      **curve_columns(curve, result.experiment.run.total_steps)})

    for row in rows:
        if row.result is not None:
            add(row.experiment.name, row.result, trial_returns(row.result),
                row.experiment.agent.warmup_steps)
    row = setting_pilot(registry, rows)
    if row is not None and registry.setting.budget_trials is not None:
        add(f"{row.experiment.name}, first {registry.setting.budget_trials} trials (the "
            "budgets')", row.result,
            budget_returns(registry, row), row.experiment.agent.warmup_steps)
    stored = _stored(reference, registry)
    if stored is not None:
        add(f"{reference}, full profile", stored, trial_returns(stored),
            stored.experiment.agent.warmup_steps)
    columns = ["curve", "trials", "settled by (steps)", "final level",
               "last window against the one before", "the rule gives (steps)"]
    return pd.DataFrame(table, columns=columns).set_index("curve")
