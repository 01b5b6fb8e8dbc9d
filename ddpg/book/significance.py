"""How surely two small groups of trials differ: the exact two-sided rank-sum
(Mann-Whitney) test, over every way of splitting the pooled trials into groups of the
two sizes.

With four trials a side there are only 70 splits, so the smallest p-value possible is
2/70 = 0.029 (one group entirely above the other); the book states the p-value beside
each comparison rather than a verdict, because a handful of seeds decides little.

The splits are counted, not listed: how many subsets of each size reach each rank sum,
one pooled trial at a time. Midranks of ties are whole or half numbers, so doubled they
index the counts exactly. Ten trials a side (184,756 splits) then costs well under a
millisecond instead of most of a second, which matters because the summary applies its
rules at every kept evaluation of the later half.
"""
from __future__ import annotations

import math

import numpy as np

MAX_SPLITS = 2**62  # the counts are 64-bit integers: exact up to here


def _midranks(values: np.ndarray) -> np.ndarray:
    """Ranks 1..n, ties given the mean of the ranks they span."""
    _, group, counts = np.unique(values, return_inverse=True, return_counts=True)
    last = np.cumsum(counts)  # the rank of each group's last member
    return (last - (counts - 1) / 2)[group]


def split_counts(doubled_ranks: np.ndarray, size: int) -> np.ndarray:
    """``counts[s]``: how many subsets of `size` of the pooled trials have doubled rank sum
    `s`. The classic subset-sum recursion: each trial either joins a subset or not."""
    ranks = [int(r) for r in doubled_ranks]
    counts = np.zeros((size + 1, sum(ranks) + 1), np.int64)
    counts[0, 0] = 1
    for i, r in enumerate(ranks):
        # Sizes from the top down, so that this trial joins each subset at most once.
        for j in range(min(i + 1, size), 0, -1):
            counts[j, r:] += counts[j - 1, :-r]
    return counts[size]


def rank_sum_p(a, b) -> float:
    """The exact two-sided p-value of the rank-sum test of samples `a` and `b`: the share
    of all splits of the pooled values into groups of their sizes whose rank sum lies at
    least as far from its mean as the observed one (ties by midranks, exact given them)."""
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    if len(a) == 0 or len(b) == 0:
        raise ValueError(f"samples: both need at least one value, got {len(a)} and {len(b)}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError("samples: every value must be finite")
    if len(a) > len(b):
        # The two-sided test is symmetric; counting subsets of the smaller size keeps every
        # intermediate count at most C(n, k), which the limit below bounds.
        a, b = b, a
    n, k = len(a) + len(b), len(a)
    if math.comb(n, k) > MAX_SPLITS:
        raise ValueError(f"samples: {len(a)} and {len(b)} values make {math.comb(n, k):,} "
                         f"splits, more than the {MAX_SPLITS:,} counted exactly")
    doubled = np.rint(2 * _midranks(np.concatenate([a, b]))).astype(np.int64)
    counts = split_counts(doubled, k)
    doubled_mean = k * (n + 1)  # twice the mean rank sum, k (n + 1) / 2
    observed = abs(int(doubled[:k].sum()) - doubled_mean)
    # Doubled sums are whole numbers: "at least as far" is exact, no slack needed.
    far = np.abs(np.arange(len(counts)) - doubled_mean) >= observed
    return float(counts[far].sum() / math.comb(n, k))
