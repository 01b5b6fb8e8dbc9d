"""The exact rank-sum test, against counts worked out by hand."""
import pytest

from ddpg.significance import rank_sum_p


def test_one_group_wholly_above_the_other_is_the_rarest_split():
    # 2 of the C(8, 4) = 70 splits put one group entirely above the other.
    assert rank_sum_p([1, 2, 3, 4], [5, 6, 7, 8]) == pytest.approx(2 / 70)
    assert rank_sum_p([5, 6, 7, 8], [1, 2, 3, 4]) == pytest.approx(2 / 70)


def test_one_swap_from_the_extreme():
    # Rank sums of the first group: 11 here (mean 18); sums at distance >= 7 from 18 are
    # 10 and 11 (1 split each) and 25 and 26 (1 each): 4 of 70.
    assert rank_sum_p([1, 2, 3, 5], [4, 6, 7, 8]) == pytest.approx(4 / 70)


def test_identical_groups_and_ties():
    assert rank_sum_p([3, 3], [3, 3]) == 1.0
    # Ties take midranks: a = [1, 2], b = [2, 3] -> ranks 1, 2.5 | 2.5, 4; a's sum 3.5 of
    # mean 5; of the 6 splits, sums 3.5, 3.5, 5, 5, 6.5, 6.5: 4 lie 1.5 or more away.
    assert rank_sum_p([1, 2], [2, 3]) == pytest.approx(4 / 6)


def test_bad_samples_are_refused():
    with pytest.raises(ValueError, match="both need at least one value"):
        rank_sum_p([], [1.0])
    with pytest.raises(ValueError, match="every value must be finite"):
        rank_sum_p([float("nan")], [1.0])
    with pytest.raises(ValueError, match="more than the 200,000 enumerated"):
        rank_sum_p(range(11), range(11))
