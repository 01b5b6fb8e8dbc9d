"""The rule that reads a budget from a pilot curve."""
import numpy as np
import pytest

from ddpg.book import budgets

STEPS = np.arange(0, 1_000_001, 50_000)


def _curves(level):
    return np.stack([level + offset for offset in (-5.0, 0.0, 5.0)])


def test_a_curve_that_plateaus_gets_its_settling_step_with_the_margin():
    # Rises from -500 to 400 by 300k steps, then stays there.
    level = np.interp(STEPS, [0, 300_000], [-500, 400])
    s = budgets.settling(STEPS, _curves(level), warmup_steps=50_000)
    assert s.final_level == pytest.approx(400)
    assert s.tolerance == pytest.approx(90)  # 10% of the 900 range
    # -500 + 900 * x / 300k comes within 90 of 400 at 270k: the first evaluation after is 300k.
    assert s.settled_step == 300_000 and s.budget == 400_000  # 375k rounded up to 50k
    assert "settled by 300,000 steps" in s.sentence()


def test_a_curve_still_rising_at_the_end_says_so():
    s = budgets.settling(STEPS, _curves(np.linspace(-500, 400, len(STEPS))))
    assert s.still_moving and s.budget is None and "still moving" in s.sentence()


def test_a_slow_steady_rise_over_many_evaluations_is_still_moving():
    # A straight line over a hundred evaluations: each three-evaluation window differs
    # from the one before by only 3% of the range, but a tenth of the curve by 10%.
    steps = np.arange(0, 1_000_001, 10_000)
    s = budgets.settling(steps, _curves(np.linspace(0, 700, len(steps))))
    assert s.still_moving
    # The same line that stops at 600k and stays is settled, with its margin.
    level = np.interp(steps, [0, 600_000], [0, 700])
    s = budgets.settling(steps, _curves(level))
    assert s.settled_step == 540_000 and s.budget == 700_000


def test_a_flat_curve_gets_the_shortest_budget_after_the_warm_up():
    s = budgets.settling(STEPS, _curves(np.full(len(STEPS), -80.0)), warmup_steps=100_000)
    assert s.settled_step == 0 and s.tolerance == budgets.MIN_TOLERANCE
    assert s.budget == 150_000


def test_the_budget_is_capped_and_short_curves_are_refused():
    steps = np.arange(0, 2_000_001, 100_000)
    level = np.interp(steps, [0, 1_200_000], [-500, 400])
    assert budgets.settling(steps, _curves(level)).budget == budgets.MAX_BUDGET
    with pytest.raises(ValueError, match="need more than 3 evaluations"):
        budgets.settling(STEPS[:3], _curves(np.zeros(3)))


def test_a_curves_reading_in_short_and_as_table_columns():
    level = np.interp(STEPS, [0, 300_000], [-500, 400])
    s = budgets.settling(STEPS, _curves(level), warmup_steps=50_000)
    assert s.phrase() == "settled by 300,000 steps"
    assert s.state().startswith(s.phrase() + " (within 90 of 400)")
    assert budgets.curve_columns(s, 1_000_000) == {
        "settled by (steps)": "300,000", "final level": "400 +- 90",
        "last window against the one before": "+0 over 3 evaluations",
        "the rule gives (steps)": "400,000"}
    rising = budgets.settling(STEPS, _curves(np.linspace(-500, 400, len(STEPS))))
    assert rising.phrase() == "still moving at the end"
    columns = budgets.curve_columns(rising, 1_000_000)
    assert columns["settled by (steps)"] == "still moving"
    assert columns["the rule gives (steps)"] == "more than 1,000,000"
    # 21 evaluations: windows of 3, the last three 45 apart from the three before them.
    assert columns["last window against the one before"] == "+135 over 3 evaluations"
