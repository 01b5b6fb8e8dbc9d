"""The claims of the thesis's future work, written down before any full result of theirs.

The thesis hopes, without running them, that weight normalization removes batch
normalization's noise, that prioritized replay speeds learning, and that a preprocessing
network phi shared by actor and critic (with a value and a model head) learns as well
with fewer parameters. Each hope is a `claims.Claim` here, with its rule, decided by the
same `claims.decide` as the thesis's own. A claim's text and rule are plain literals:
`tests/experiments/test_committed_results.py` checks that each stood, word for word, in
the code that produced its experiments' first full results.
"""
from __future__ import annotations

import numpy as np

from ddpg.book.claims import Claim
from ddpg.book.measures import (FinalComparison, action_change, compare_final_returns,
                                final_outcomes, trial_returns)
from ddpg.book.results import Shown
from ddpg.book.tables import of_trials, whole

REFERENCE = "baseline"
BATCH_NORM = ("batch_norm_canonical", "batch_norm_ddpg_paper")
# How a measurement names each batch-norm placement (as the evaluation chapter does).
BATCH_NORM_LABELS = {"batch_norm_canonical": "canonical", "batch_norm_ddpg_paper": "the DDPG paper's"}
EARLY = 0.5  # "sooner": the test returns over the first half of the budget


def early_returns(shown: Shown, until: float = EARLY) -> np.ndarray:
    """Per trial, the mean test return over the evaluations in the first `until` of the
    budget (the one at step 0 included): the area under its early curve, over its width."""
    result = shown.result
    early = np.asarray(result.eval_steps) <= until * result.experiment.run.total_steps
    return trial_returns(result)[:, early].mean(axis=1)


def _as_well(name: str, reference: str = REFERENCE):
    """(holds, measured): the median final return is not below the reference's lower quartile."""
    def check(s):
        c = compare_final_returns(s[name].result, s[reference].result)
        q25, m = float(np.percentile(c.reference, 25)), float(np.median(c.variant))
        return m >= q25, f"median {whole(m)} vs reference lower quartile {whole(q25)} ({c.test_text()})"
    return check


def _balances_where_batch_norm_does_not(name: str):
    as_well = _as_well(name)

    def check(s):
        ok, measured = as_well(s)
        flags = {n: final_outcomes(s[n].result)["balances"] for n in (name,) + BATCH_NORM}
        share = {n: float(np.mean(f)) for n, f in flags.items()}
        ok = ok and all(share[name] > share[n] for n in BATCH_NORM)
        # Counts, not shares: while the variant has 2 of its 10 trials, "2 of 2" says so.
        counts = [of_trials(flags[n]) for n in BATCH_NORM]
        against = (f"{counts[0]} in each placement" if len(set(counts)) == 1 else
                   " and ".join(f"{c} ({BATCH_NORM_LABELS[n]})" for c, n in zip(counts, BATCH_NORM)))
        return ok, f"{measured}; {of_trials(flags[name])} trials balance, against batch norm's {against}"
    return check


def _sooner(name: str, reference: str = REFERENCE):
    def check(s):
        early = FinalComparison(early_returns(s[name]), early_returns(s[reference]))
        a, b = float(np.median(early.variant)), float(np.median(early.reference))
        # The rank-sum test beside the rule, which has no margin: it says how surely the
        # two groups of trials differ at all, and decides nothing.
        return a > b, (f"median mean test return over the first half of the budget: "
                       f"{whole(a)} vs the reference's {whole(b)} ({early.test_text()})")
    return check


def _higher(name: str, other: str, label: str):
    def check(s):
        c = compare_final_returns(s[name].result, s[other].result)
        return float(np.median(c.variant)) > float(np.median(c.reference)), \
            f"{c.medians_text()}, against {label}"
    return check


def _smoother_and_higher(name: str, reference: str = REFERENCE):
    def check(s):
        a, b = (float(np.median(action_change(s[n].result))) for n in (name, reference))
        c = compare_final_returns(s[name].result, s[reference].result)
        higher = float(np.median(c.variant)) > float(np.median(c.reference))
        return a < b and higher, (f"median action change per step {a:.2f} vs the reference's "
                                  f"{b:.2f}; final return {c.medians_text()}")
    return check


# A hope of the thesis's future work was never tested there, so there is nothing to
# reproduce: its verdict says whether its rule holds, in these words.
HOPE_SIDES = {"not reproduced": "does not hold", "reproduced": "holds"}


def as_hope(verdict: str) -> str:
    """A verdict of `decide` in a hope's words: "holds (provisional: ...)" for "reproduced
    (provisional: ...)"; "not tested" stays as it is."""
    for side, words in HOPE_SIDES.items():  # "not reproduced" first: it contains the other
        if verdict.startswith(side):
            return words + verdict[len(side):]
    return verdict


FUTURE_CLAIMS = (
    Claim("Weight normalization learns as well as the reference and balances where batch "
          "normalization does not",
          ("weight_norm", REFERENCE) + BATCH_NORM,
          "median final return not below the reference's lower quartile, and a larger share "
          "of trials balancing at the last test than either batch-norm placement",
          _balances_where_batch_norm_does_not("weight_norm"),
          if_not=("Weight normalization changes only how the weights are written, and it "
                  "starts equal to the plain network. So it keeps the reference's weaknesses: "
                  "its actors can pin at a rail as the reference's do (appendix A)."),
          figure="section 5.2", anchor="future_work#fig-normalization",
          measure="final return; trials balancing against batch norm's",
          labels=("weight normalization", "the reference", "canonical batch norm",
                  "the DDPG paper's batch norm")),
    Claim("Layer normalization learns as well as the reference and balances where batch "
          "normalization does not",
          ("layer_norm", REFERENCE) + BATCH_NORM,
          "median final return not below the reference's lower quartile, and a larger share "
          "of trials balancing at the last test than either batch-norm placement",
          _balances_where_batch_norm_does_not("layer_norm"),
          if_not=("Layer normalization rescales each sample's hidden units, and so the size "
                  "of the critic's gradient in the action, which sets the actor's steps. "
                  "Table 4.1's learning rates were chosen without it."),
          figure="section 5.2", anchor="future_work#fig-normalization",
          measure="final return; trials balancing against batch norm's",
          labels=("layer normalization", "the reference", "canonical batch norm",
                  "the DDPG paper's batch norm")),
    Claim("Prioritized replay learns sooner than the reference",
          ("prioritized_replay", REFERENCE),
          "a higher median, over trials, of the mean test return over the first half of the "
          "budget",
          _sooner("prioritized_replay"),
          if_not=("Early on the critic is wrong everywhere, so the largest TD errors need not "
                  "mark useful transitions. The importance weights' exponent is still small "
                  "then, so they undo little of the sampling's bias."),
          figure="section 6", anchor="future_work#fig-prioritized",
          measure="mean test return over the first half",
          labels=("prioritized replay", "the reference")),
    Claim("A first layer shared by actor and critic learns as well as the reference, with "
          "fewer parameters",
          ("shared_phi", REFERENCE),
          "median final return not below the reference's lower quartile (the parameters are "
          "fewer by construction, and counted beside it)",
          _as_well("shared_phi"),
          if_not=("Each optimiser moves the shared layer by a step of Adam's size, whatever "
                  "its gradient's scale. So the actor's step reshapes the features the "
                  "critic's values rest on, once per update. A run with the actor's gradient "
                  "stopped at the shared layer would test this."),
          figure="section 6", anchor="future_work#fig-shared",
          measure="median final return against the reference's lower quartile",
          labels=("the shared layer", "the reference")),
    Claim("A value head and a model head on the shared layer help it learn",
          ("shared_phi_model_value", "shared_phi"),
          "a higher median final return than the shared layer without heads",
          _higher("shared_phi_model_value", "shared_phi", "the shared layer without heads"),
          if_not=("The heads' losses move the shared layer too, with weights declared, not "
                  "tuned. A model head weighted too heavily pulls the features toward "
                  "predicting the next state rather than the value."),
          figure="section 6, Figure 6.1", anchor="future_work#fig-shared",
          measure="median final return against the shared layer's",
          labels=("the shared layer with heads", "the one without")),
    Claim("With both remedies the reference's final actions switch less and score higher",
          ("baseline_freed", REFERENCE),
          "a lower median change of action per step in the last test episode, and a higher "
          "median final return, than the reference",
          _smoother_and_higher("baseline_freed"),
          if_not=("Both remedies were chosen for the sparse reward. On the reference's reward "
                  "a policy that switches from rail to rail can score well, so nothing asks "
                  "its actions to change less."),
          figure="remedies", anchor="future_work#fig-reference-freed",
          measure="action change per step; final return",
          labels=("the remedied reference", "the reference")),
)


def future_claim_experiments() -> list[str]:
    """Every experiment some future-work claim rests on, in the order they are named."""
    return list(dict.fromkeys(n for claim in FUTURE_CLAIMS for n in claim.experiments))
