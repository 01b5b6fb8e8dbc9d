"""What the book's chapters share, in one import: which results they show
(`ddpg.book.results`), the outcome measures (`ddpg.book.measures`), the plots (`ddpg.book.plots`),
the algorithm listings (`ddpg.book.listings`), how numbers are written (`ddpg.book.tables`) and
the thesis's claims with their rules (`ddpg.book.claims`). Each lives in its own module;
chapters write ``from ddpg import book``.
"""
from __future__ import annotations

from ddpg.book.results import (DEFAULT_PROFILE, EVALUATION_EXPERIMENTS, FALLBACK_PROFILE,
                               PROFILE_ENV, REMEDIES, Shown, book_profile, profile_notice, results)
from ddpg.book.claims import (CLAIMS, Claim, claim_experiments, comparable,
                              differing_verdicts, later_half_holds, outcome_sentence,
                              reproduction_rows, verdict_tally)
from ddpg.book.tables import whole
from ddpg.book.listings import algorithm_html, source_of
from ddpg.book.measures import (FULL_FORCE, PINNED, UPRIGHT, FinalComparison, action_change,
                                balances, compare_final_returns, final_outcomes, full_force_share, late_balance_share,
                                late_balanced_counts, pinned, pinned_over_training, reward_offset, stays_pinned,
                                swings_up, trial_returns, unshifted_final_returns, upright_band, upright_band_steps,
                                band_entries, pinned_sentence, pinned_threshold_rows, stays_pinned_cases,
                                stays_pinned_phrase)
from ddpg.book.plots import (final_episodes_figure, paired_trials_figure, pinned_figure,
                             plot_returns, returns_figure, trajectories_figure)

__all__ = [
    "CLAIMS", "Claim", "DEFAULT_PROFILE", "EVALUATION_EXPERIMENTS", "FALLBACK_PROFILE",
    "FULL_FORCE", "PINNED", "PROFILE_ENV", "REMEDIES", "Shown", "UPRIGHT", "action_change",
    "FinalComparison", "algorithm_html", "balances", "book_profile", "claim_experiments",
    "comparable", "compare_final_returns", "differing_verdicts",
    "final_episodes_figure", "final_outcomes", "full_force_share", "late_balance_share",
    "late_balanced_counts", "later_half_holds", "outcome_sentence", "paired_trials_figure",
    "pinned", "pinned_figure", "pinned_over_training", "pinned_sentence",
    "pinned_threshold_rows", "plot_returns",
    "profile_notice", "reproduction_rows", "results", "returns_figure", "reward_offset",
    "source_of",
    "stays_pinned", "stays_pinned_cases", "stays_pinned_phrase", "swings_up", "trajectories_figure",
    "trial_returns", "unshifted_final_returns", "upright_band", "upright_band_steps", "band_entries",
    "verdict_tally", "whole"]
