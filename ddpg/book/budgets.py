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
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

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

    def state(self) -> str:
        """Where the curve stands, as a phrase: "still moving at the end (...)" or
        "settled by N steps (...)"."""
        if not self.still_moving:
            return (f"settled by {self.settled_step:,} steps (within {self.tolerance:.0f} of "
                    f"{self.final_level:.0f})")
        way = "above" if self.drift >= 0 else "below"
        return (f"still moving at the end (final level {self.final_level:.0f} +- "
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
    if abs(drift) > tolerance / 2 or (outside.size and first >= len(median) - FINAL_EVALUATIONS + 1):
        return Settling(None, None, final, tolerance, drift, window)
    settled = int(steps[first])
    budget = ROUND_TO * math.ceil(settled * MARGIN / ROUND_TO)
    budget = max(budget, ROUND_TO * math.ceil((warmup_steps + ROUND_TO) / ROUND_TO))
    return Settling(settled, min(budget, MAX_BUDGET), final, tolerance, drift, window)
