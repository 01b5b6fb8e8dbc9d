"""The thesis's claims as data: each claim's text, the experiments it rests on, its
thresholds, and the rule that decides it; the rule's sentence is built from the same
numbers the rule uses, so the two cannot drift apart."""
from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from ddpg.book_results import DEFAULT_PROFILE, Shown
from ddpg.measures import final_outcomes, trial_returns

# The thresholds of the rules.
CONSISTENT = 0.8      # "learns consistently": this share of trials balances at the end
SWINGS = 0.5          # "swings up": at least this share of trials gets the pole upright
FAILS = 0.2           # "fails to balance" / "learns nothing": at most this share balances
SPARSE_GAIN_STEPS = 10  # "learns nothing": less gain than this many upright steps' reward


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim of the thesis's evaluation and the rule this book decides it by."""

    text: str
    experiments: tuple[str, ...]
    rule: str
    check: Callable[[dict[str, Shown]], tuple[bool, str]]  # -> (holds, what was measured)


def _n(x: float) -> str:
    """A return for a table cell: whole units, and never "-0"."""
    return f"{int(round(x))}"


def _median(shown: Shown) -> float:
    return float(np.median(final_outcomes(shown.result)["return"]))


def _fraction(shown: Shown, key: str) -> float:
    return float(np.mean(final_outcomes(shown.result)[key]))


def _sparse_magnitude(shown: Shown) -> float:
    return float(shown.result.experiment.task.reward_params.get("magnitude", 1.0))


def _initial_median(shown: Shown) -> float:
    return float(np.median(trial_returns(shown.result)[:, 0]))


def _consistent(name):
    def check(s):
        b = _fraction(s[name], "balances")
        return b >= CONSISTENT, f"{b:.0%} of trials balance"
    return check


def _batch_norm(s):
    parts, ok = [], True
    for name in ("batch_norm_canonical", "batch_norm_ddpg_paper"):
        u, b = _fraction(s[name], "swings_up"), _fraction(s[name], "balances")
        ok &= u >= SWINGS and b <= FAILS
        parts.append(f"{name.removeprefix('batch_norm_')}: {u:.0%} swing up, {b:.0%} balance")
    return ok, "; ".join(parts)


def _worse(name):
    def check(s):
        q25 = float(np.percentile(final_outcomes(s["baseline"].result)["return"], 25))
        m = _median(s[name])
        return m < q25, f"median {_n(m)} vs reference lower quartile {_n(q25)}"
    return check


def _sparse_nothing(s):
    x = s["sparse_k1_warmup10k"]
    gain, b = _median(x) - _initial_median(x), _fraction(x, "balances")
    return gain < SPARSE_GAIN_STEPS * _sparse_magnitude(x) and b <= FAILS, \
        f"median gain {_n(gain)} over the initial policy, {b:.0%} balance"


def _k4_helps(s):
    one, four = s["sparse_k1_warmup10k"], s["sparse_k4_warmup10k"]
    a, b = _median(one) / _sparse_magnitude(one), _median(four) / _sparse_magnitude(four)
    return b > a, f"median return / k: {_n(b)} (k = 4) vs {_n(a)} (k = 1)"


def _warmup_helps(s):
    m = [_median(s[f"sparse_k4_warmup{w}"]) for w in ("10k", "50k")]
    return m[1] > m[0], f"median {_n(m[1])} (50k) vs {_n(m[0])} (10k)"


def _bias_helps(s):
    # Which of the two is the thesis's "zero start" is read off the data, not the name: the
    # one whose initial policy scores nearer zero. Under a setting whose reward is already
    # about zero while the pole hangs, the declared shift is the negative one instead.
    zero, biased = sorted((s["baseline"], s["reward_shift"]), key=lambda x: abs(_initial_median(x)))
    fz, fb = _fraction(zero, "balances"), _fraction(biased, "balances")
    return fb > fz, (f"{fb:.0%} of trials balance with the negative start "
                     f"({biased.result.experiment.name}, initial median {_n(_initial_median(biased))}) "
                     f"vs {fz:.0%} with the zero start ({zero.result.experiment.name}, "
                     f"{_n(_initial_median(zero))})")


_WORSE = "median final return below the reference's lower quartile"

CLAIMS = (
    Claim("The reference (handcrafted reward, no batch normalization) learns to swing up "
          "and balance, consistently", ("baseline",),
          f"at least {CONSISTENT:.0%} of trials balance at the last evaluation",
          _consistent("baseline")),
    Claim("Batch normalization (either placement) swings up but fails to balance",
          ("batch_norm_canonical", "batch_norm_ddpg_paper"),
          f"each placement: at least {SWINGS:.0%} of trials swing up, at most {FAILS:.0%} "
          "balance", _batch_norm),
    Claim("Without target networks the agent does worse", ("no_target_network", "baseline"),
          _WORSE, _worse("no_target_network")),
    Claim("Without experience replay the agent does worse", ("no_replay", "baseline"),
          _WORSE, _worse("no_replay")),
    Claim("A sparse reward with k = 1 and a 10k warm-up learns nothing", ("sparse_k1_warmup10k",),
          f"median gain over the initial policy under {SPARSE_GAIN_STEPS} upright steps' "
          f"reward, at most {FAILS:.0%} balance", _sparse_nothing),
    Claim("Raising the sparse reward to k = 4 helps", ("sparse_k1_warmup10k", "sparse_k4_warmup10k"),
          "median final return divided by k larger with k = 4", _k4_helps),
    Claim("A longer warm-up (50k rather than 10k) helps", ("sparse_k4_warmup10k", "sparse_k4_warmup50k"),
          "median final return larger with the 50k warm-up", _warmup_helps),
    Claim("With k = 4 and a 100k warm-up the policy is near optimal", ("sparse_k4_warmup100k",),
          f"at least {CONSISTENT:.0%} of trials balance at the last evaluation",
          _consistent("sparse_k4_warmup100k")),
    Claim("A reward that is negative while the pole hangs learns more consistently than the "
          "same reward shifted so that the initial policy scores about zero (section 5.1)",
          ("baseline", "reward_shift"),
          "a larger share of trials balances at the last evaluation with the reward whose "
          "initial policy scores further below zero", _bias_helps),
)


def claim_experiments() -> list[str]:
    """Every experiment some claim rests on, in the order the claims name them."""
    return list(dict.fromkeys(name for claim in CLAIMS for name in claim.experiments))


def reproduction_rows(shown: dict[str, Shown]) -> list[dict]:
    """One row per claim of the thesis: the rule, what was measured, and the verdict.

    The verdict is ``reproduced`` or ``not reproduced`` only when every experiment the
    claim rests on comes from the full profile; otherwise ``not tested`` (a smoke run is
    shorter than the warm-up, so it can neither confirm nor refute a claim), with what
    the rule gives on the data shown. A verdict on results that hold only some of their
    trials says so: provisional, and how many."""
    rows = []
    for claim in CLAIMS:
        holds, measured = claim.check(shown)
        names = claim.experiments
        profiles = sorted({shown[n].profile for n in names})
        full = profiles == [DEFAULT_PROFILE]
        partial = [n for n in names if not shown[n].result.complete]
        verdict = ("reproduced" if holds else "not reproduced") if full else \
            f"not tested ({', '.join(profiles)} profile; the rule {'holds' if holds else 'fails'})"
        if full and partial:
            counts = ", ".join(f"{len(shown[n].result.trials)} of "
                               f"{shown[n].result.trials_declared} trials" for n in partial)
            verdict += f" (provisional: {counts})"
        rows.append({"claim of the thesis": claim.text, "rule": claim.rule, "measured": measured,
                     "profile": ", ".join(profiles), "verdict": verdict})
    return rows
