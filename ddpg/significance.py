"""How surely two small groups of trials differ: the exact two-sided rank-sum
(Mann-Whitney) test, by enumerating every way of splitting the pooled trials.

With four trials a side there are only 70 splits, so the smallest p-value possible is
2/70 = 0.029 (one group entirely above the other); the book states the p-value beside
each comparison rather than a verdict, because a handful of seeds decides little.
"""
from __future__ import annotations

import itertools
import math

import numpy as np

MAX_SPLITS = 200_000  # C(20, 10) = 184,756: ten trials a side is the largest enumerated


def _midranks(values: np.ndarray) -> np.ndarray:
    """Ranks 1..n, ties given the mean of the ranks they span."""
    _, group, counts = np.unique(values, return_inverse=True, return_counts=True)
    last = np.cumsum(counts)  # the rank of each group's last member
    return (last - (counts - 1) / 2)[group]


def rank_sum_p(a, b) -> float:
    """The exact two-sided p-value of the rank-sum test of samples `a` and `b`: the share
    of all splits of the pooled values into groups of their sizes whose rank sum lies at
    least as far from its mean as the observed one (ties by midranks, exact given them)."""
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    if len(a) == 0 or len(b) == 0:
        raise ValueError(f"samples: both need at least one value, got {len(a)} and {len(b)}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError("samples: every value must be finite")
    n = len(a) + len(b)
    if math.comb(n, len(a)) > MAX_SPLITS:
        raise ValueError(f"samples: {len(a)} and {len(b)} values make {math.comb(n, len(a)):,} "
                         f"splits, more than the {MAX_SPLITS:,} enumerated")
    ranks = _midranks(np.concatenate([a, b]))
    mean = len(a) * (n + 1) / 2
    observed = abs(ranks[:len(a)].sum() - mean)
    sums = np.array([ranks[list(c)].sum() for c in itertools.combinations(range(n), len(a))])
    # A little slack so that sums equal to the observed one in exact arithmetic count.
    return float(np.mean(np.abs(sums - mean) >= observed - 1e-9))
