"""The exact rank-sum test, against counts worked out by hand."""
import itertools
import math

import numpy as np
import pytest

from ddpg.book.significance import rank_sum_p, split_counts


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
    with pytest.raises(ValueError, match="counted exactly"):
        rank_sum_p(range(40), range(40))


def _enumerated_p(a, b):
    """The definition, split by split: the reference the counted test must match."""
    pooled = np.concatenate([a, b])
    _, group, counts = np.unique(pooled, return_inverse=True, return_counts=True)
    ranks = (np.cumsum(counts) - (counts - 1) / 2)[group]
    mean = len(a) * (len(pooled) + 1) / 2
    observed = abs(ranks[:len(a)].sum() - mean)
    sums = [ranks[list(c)].sum() for c in itertools.combinations(range(len(pooled)), len(a))]
    return np.mean(np.abs(np.array(sums) - mean) >= observed - 1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_counted_splits_match_every_split_enumerated(seed):
    rng = np.random.default_rng(seed)
    n_a, n_b = rng.integers(1, 8, size=2)
    # Values drawn from a few levels, so that ties (half-integer midranks) are common.
    a, b = (rng.integers(0, 6, size=n).astype(float) for n in (n_a, n_b))
    assert rank_sum_p(a, b) == pytest.approx(_enumerated_p(a, b), abs=1e-12)


def test_split_counts_add_up_to_every_split():
    counts = split_counts(np.arange(2, 41, 2), 10)  # ranks 1..20, no ties, doubled
    assert counts.sum() == math.comb(20, 10)
    assert counts[110] == 1  # only ranks 1..10 sum to 55, doubled 110


def test_ten_trials_a_side_wholly_apart():
    assert rank_sum_p(range(10), range(10, 20)) == pytest.approx(2 / math.comb(20, 10))
