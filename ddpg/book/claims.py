"""The thesis's claims as data: each claim's text, the experiments it rests on, its
thresholds, and the rule that decides it; the rule's sentence is built from the same
numbers the rule uses, so the two cannot drift apart."""
from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from ddpg.book.tables import agree, of_trials, whole
from ddpg.book.measures import (FinalComparison, as_of, compare_final_returns, final_outcomes,
                                late_balance_share, late_evaluations, pinned, trial_returns,
                                upright_band_steps)
from ddpg.book.results import DEFAULT_PROFILE, Shown

# The thresholds of the rules.
CONSISTENT = 0.8      # "learns consistently": this share of trials balances at the end
SWINGS = 0.5          # "swings up": at least this share of trials gets the pole upright
FAILS = 0.2           # "fails to balance" / "learns nothing": at most this share balances
SPARSE_GAIN_STEPS = 10  # "learns nothing": less gain than this many steps in the band pay


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim of the thesis's evaluation and the rule this book decides it by."""

    text: str
    experiments: tuple[str, ...]
    rule: str
    check: Callable[[dict[str, Shown]], tuple[bool, str]]  # -> (holds, what was measured)
    # What may explain a verdict of "not reproduced" on this book's setting: hypotheses
    # pointing at what the fidelity chapter computes, never numbers of a run.
    if_not: str = ""
    figure: str = ""    # the thesis's figure (or section) the claim is read from
    anchor: str = ""    # the book's figure that shows it: "page#label"
    measure: str = ""   # what the rule reads, in a few words, for the at-a-glance table
    # A short name for each of `experiments`, in its order, where there are several: what
    # a count per run is labelled with (never the experiment's name, which is for the CLI).
    labels: tuple[str, ...] = ()


def _median(shown: Shown) -> float:
    return float(np.median(final_outcomes(shown.result)["return"]))


def _fraction(shown: Shown, key: str) -> float:
    return float(np.mean(final_outcomes(shown.result)[key]))


def _of(shown: Shown, key: str) -> str:
    """How many of the trials an outcome holds for at the last evaluation, as "4 of 10"."""
    return of_trials(final_outcomes(shown.result)[key])


def _sparse_magnitude(shown: Shown) -> float:
    return float(shown.result.experiment.task.reward_params.get("magnitude", 1.0))


def _initial_median(shown: Shown) -> float:
    return float(np.median(trial_returns(shown.result)[:, 0]))


def _consistent(name):
    def check(s):
        b = _fraction(s[name], "balances")
        return b >= CONSISTENT, f"{_of(s[name], 'balances')} trials balance"
    return check


BATCH_NORM_PLACEMENTS = (("batch_norm_canonical", "canonical"),
                         ("batch_norm_ddpg_paper", "the DDPG paper's"))


def placement_miss(shown: Shown) -> str:
    """Which half of Fig. 5.3's rule a batch-norm placement misses; "" where it meets both."""
    swings, balances = _fraction(shown, "swings_up"), _fraction(shown, "balances")
    return ("swings up too rarely" if swings < SWINGS else
            "balances too often" if balances > FAILS else "")


def _batch_norm(s):
    return (not any(placement_miss(s[n]) for n, _ in BATCH_NORM_PLACEMENTS),
            "; ".join(f"{label}: {_of(s[n], 'swings_up')} swing up, {_of(s[n], 'balances')} "
                      "balance" for n, label in BATCH_NORM_PLACEMENTS))


def _worse(name):
    def check(s):
        c = compare_final_returns(s[name].result, s["baseline"].result)
        q25, m = float(np.percentile(c.reference, 25)), float(np.median(c.variant))
        # The rank-sum p-value says how surely the two groups of trials differ at all; it
        # is reported beside the rule, which it does not change.
        return m < q25, (f"median {whole(m)} vs reference lower quartile {whole(q25)} "
                         f"({c.test_text()})")
    return check


def _sparse_nothing(s):
    x = s["sparse_k1_warmup10k"]
    gain, b = _median(x) - _initial_median(x), _fraction(x, "balances")
    return gain < SPARSE_GAIN_STEPS * _sparse_magnitude(x) and b <= FAILS, \
        f"median gain {whole(gain)} over the initial policy, {_of(x, 'balances')} balance"


def _more_in_band(before: str, after: str, label_before: str, label_after: str):
    """A sparse claim that `after` learns more than `before`, in the units the sparse reward
    pays for: median steps in its upright band in the last test episode. Not the return (over
    k where k differs): the action cost is not scaled by k, and an actor pinned at a rail
    (-30, the whole episode's cost) against one that does nothing (0) differs by it alone,
    neither having reached the goal."""
    def check(s):
        a, b = (float(np.median(upright_band_steps(s[name].result))) for name in (before, after))
        return b > a, (f"median steps in the upright band in the last test episode: "
                       f"{whole(b)} ({label_after}) vs {whole(a)} ({label_before})")
    return check


_k4_helps = _more_in_band("sparse_k1_warmup10k", "sparse_k4_warmup10k", "k = 1", "k = 4")
_warmup_helps = _more_in_band("sparse_k4_warmup10k", "sparse_k4_warmup50k", "10k", "50k")


def _bias_helps(s):
    # Which of the two is the thesis's "zero start" is read off the data, not the name: the
    # one whose initial policy scores nearer zero. Under a setting whose reward is already
    # about zero while the pole hangs, the declared shift is the negative one instead.
    zero, biased = sorted((s["baseline"], s["reward_shift"]), key=lambda x: abs(_initial_median(x)))
    fz, fb = _fraction(zero, "balances"), _fraction(biased, "balances")
    # How surely the two differ at all, beside the rule: the final returns with each
    # reward's shift taken out (exact: every episode runs the full length) are on one scale.
    c = compare_final_returns(biased.result, zero.result)

    def which(x):
        shift = float(x.result.experiment.task.reward_params.get("shift", 0.0))
        return f"the reward shifted by {shift:+g}" if shift else "the unshifted reward"
    return fb > fz, (f"{_of(biased, 'balances')} trials balance with the negative start "
                     f"({which(biased)}, initial median {whole(_initial_median(biased))}) "
                     f"vs {_of(zero, 'balances')} with the zero start ({which(zero)}, initial median "
                     f"{whole(_initial_median(zero))}); final returns without the shift, "
                     f"{c.medians_text()}")


_WORSE = "median final return below the reference's lower quartile"

CLAIMS = (
    Claim("The reference learns to swing up and balance, consistently", ("baseline",),
          f"at least {CONSISTENT:.0%} of trials balance at the last evaluation",
          _consistent("baseline"),
          figure="5.2", anchor="evaluation#fig-baseline",
          measure="trials balancing at the last test",
          if_not=("Beyond the setting, which the fidelity chapter derives: the rule reads one "
                  "last test per trial, so a policy that holds the pole at most tests and drops "
                  "it at one counts against the claim. The evaluation chapter's later-half share "
                  "shows how often that happens. And Table 4.1's values were tuned on the "
                  "thesis's own pole, whose model is not given.")),
    Claim("Batch normalization (either placement) swings up but fails to balance",
          ("batch_norm_canonical", "batch_norm_ddpg_paper"),
          f"each placement: at least {SWINGS:.0%} of trials swing up, at most {FAILS:.0%} "
          "balance", _batch_norm,
          figure="5.3", anchor="evaluation#fig-batch-norm",
          measure="each placement must swing up and not balance",
          labels=("canonical", "the DDPG paper's"),
          if_not=("Here an update normalises with the minibatch's statistics, and acting uses "
                  "the running averages; the thesis does not say which it acted with. The DDPG "
                  "paper's placement pins its actors at a rail before they swing up. Appendix A "
                  "shows why a pinned actor stays pinned: its tanh passes no gradient.")),
    Claim("Without target networks the agent does worse", ("no_target_network", "baseline"),
          _WORSE, _worse("no_target_network"),
          figure="5.4", anchor="evaluation#fig-no-target",
          measure="median final return against the reference's lower quartile",
          labels=("no target networks", "the reference"),
          if_not=("Table 4.1's tau of 1e-3 makes value spread slowly; the bridge's tau_1e-3 "
                  "point measures what that costs on this pole. Without target networks the "
                  "targets move at once. Within one budget that can help as much as their "
                  "instability hurts.")),
    Claim("Without experience replay the agent does worse", ("no_replay", "baseline"),
          _WORSE, _worse("no_replay"),
          figure="5.5", anchor="evaluation#fig-no-replay",
          measure="median final return against the reference's lower quartile",
          labels=("no replay", "the reference"),
          if_not=("Training on the last minibatch makes the updates correlated and nearly "
                  "on-policy, which the claim expects to hurt. If it does not here, the "
                  "reference may be too variable for its lower quartile to separate the two: see "
                  "its later-half share in the evaluation chapter.")),
    Claim("A sparse reward with k = 1 and a 10k warm-up learns nothing", ("sparse_k1_warmup10k",),
          f"a median gain over the initial policy below what {SPARSE_GAIN_STEPS} steps in the "
          f"band pay, and at most {FAILS:.0%} of trials balance", _sparse_nothing,
          figure="5.6", anchor="evaluation#fig-sparse-k1",
          measure="gain over the initial policy; trials balancing",
          if_not=("The sparse reward is the thesis's, but the agent lacks the critic's L2, which "
                  "the bridge names as what stops Table 4.1 learning here. The thesis's agent, "
                  "with the L2, may have learned nothing for that reason as much as for the "
                  "reward's. Its twin with both remedies of appendix B, a leaky critic and the "
                  "saturation cost, tests it.")),
    Claim("Raising the sparse reward to k = 4 helps", ("sparse_k1_warmup10k", "sparse_k4_warmup10k"),
          "more steps (median) in the reward's upright band in the last test episode with "
          "k = 4", _k4_helps,
          figure="5.7", anchor="evaluation#fig-sparse-k4",
          measure="median steps in the upright band, last test", labels=("k = 1", "k = 4"),
          if_not=("The thesis's networks may let the actors pin at a rail and the critics' units "
                  "die, and then k is not what these runs test: appendices A and B count both. "
                  "Adam's steps hardly depend on the loss's scale, so k matters mainly against "
                  "what does not scale with it: here the action cost, which every step pays. "
                  "The same pair of runs with both remedies asks the question of an agent that "
                  "survives.")),
    Claim("A longer warm-up (50k rather than 10k) helps", ("sparse_k4_warmup10k", "sparse_k4_warmup50k"),
          "more steps (median) in the reward's upright band in the last test episode with "
          "the 50k warm-up", _warmup_helps,
          figure="5.8", anchor="evaluation#fig-sparse-50k",
          measure="median steps in the upright band, last test",
          labels=("10k warm-up", "50k warm-up"),
          if_not=("A longer warm-up fills the memory with the initial policy's transitions. It "
                  "helps only where those reach the reward's band; the evaluation chapter "
                  "measures how often the author's noise does. With the thesis's networks the "
                  "actors may pin first (appendices A and B), so the same pair with both "
                  "remedies asks it again.")),
    Claim("With k = 4 and a 100k warm-up the policy is near optimal", ("sparse_k4_warmup100k",),
          f"at least {CONSISTENT:.0%} of trials balance at the last evaluation",
          _consistent("sparse_k4_warmup100k"),
          figure="5.9", anchor="evaluation#fig-sparse-100k",
          measure="trials balancing at the last test",
          if_not=("The pilot of this very experiment, with Table 4.1's L2, learned nothing by "
                  "its end. Without the L2, the actors may still pin at a rail and the critics "
                  "go flat (their value stops changing with the action), as appendix B finds "
                  "with the 10k warm-up. Its twin with both "
                  "remedies asks it again.")),
    # Said of two rewards a constant apart, not of "the reward" and "its shift": the thesis
    # shifts its negative reward up to zero, the chosen setting shifts its zero one down.
    Claim("Of two rewards a constant apart, the one negative while the pole hangs learns more "
          "consistently than the one near zero there (section 5.1)",
          ("baseline", "reward_shift"),
          "a larger share of trials balances at the last evaluation with the reward whose "
          "initial policy scores further below zero", _bias_helps,
          figure="section 5.1", anchor="evaluation#fig-shift-noise",
          measure="trials balancing at the last test", labels=("unshifted", "shifted"),
          if_not=("A constant shift changes no policy's ranking. It changes learning because an "
                  "episode's last step is stored as terminal, so the shifted values depend on "
                  "the steps left, which the state does not show. It also moves the targets away "
                  "from the critic's initial outputs near zero.")),
)


def claim_experiments() -> list[str]:
    """Every experiment some claim rests on, in the order the claims name them."""
    return list(dict.fromkeys(name for claim in CLAIMS for name in claim.experiments))


def later_half_holds(claim: Claim, shown: dict[str, Shown]) -> tuple[int, int]:
    """At how many of the later half's kept evaluations the claim's rule holds, as a check
    on a verdict that reads one last episode per trial: the rule applied to its
    experiments as they stood at each kept evaluation from half their budget on (the
    last included), the experiments paired from their ends. Returns (holds, evaluations).
    It decides nothing: the verdict stays the rule's at the last evaluation."""
    late = {n: late_evaluations(shown[n].result) for n in claim.experiments}
    count = min(len(v) for v in late.values())
    holds = 0
    for i in range(count):
        then = dict(shown)
        for n, kept in late.items():
            then[n] = shown[n]._replace(result=as_of(shown[n].result, int(kept[len(kept) - count + i])))
        holds += bool(claim.check(then)[0])
    return holds, count


# How a claim's setting is named: the reward and what the fidelity chapter found decisive,
# the critic's L2 and the control step. Read off the experiment that ran, never typed.
REWARD_NAMES = {"handcrafted": "the thesis's reward", "sparse": "the sparse reward",
                "swingup": "dm_control's swing-up reward",
                "swingup_sparse": "dm_control's sparse swing-up reward"}


def setting_label(experiment) -> str:
    """What an experiment ran on, from its resolved config: its reward (with k and any
    shift), whether the critic had Table 4.1's L2, and the control step."""
    task, agent = experiment.task, experiment.agent
    reward = REWARD_NAMES.get(task.reward, task.reward)
    if task.reward == "sparse":
        reward += f" (k = {float(task.reward_params.get('magnitude', 1.0)):g})"
    if task.reward_params.get("shift"):
        reward += f" shifted by {float(task.reward_params['shift']):+g}"
    parts = [reward]
    l2 = getattr(agent, "critic_weight_decay", None)  # DQN has no critic of that name
    if l2 is not None:
        parts.append("with the critic's L2" if l2 else "no critic L2")
    if getattr(agent, "critic_activation", "relu") != "relu":
        parts.append(f"a {agent.critic_activation.replace('_', ' ')} critic")
    if getattr(agent, "actor_saturation_penalty", 0.0):
        parts.append("the saturation cost")
    parts.append(f"{task.control_timestep:g} s step")
    return ", ".join(parts)


def claim_label(claim: Claim, shown: dict[str, Shown]) -> str:
    """The claim as the summary names it: its text, then the settings its experiments ran on
    (`setting_label`, each once, the claimed one first), so that no label names a setting
    its runs did not have."""
    labels = dict.fromkeys(setting_label(shown[n].result.experiment)
                           for n in reversed(claim.experiments))
    return f"{claim.text} (on {' against '.join(labels)})"


def decide(claim: Claim, shown: dict[str, Shown]) -> tuple[str, str]:
    """The claim's verdict on these results, and what its rule measured.

    The verdict is ``reproduced`` or ``not reproduced`` only when every experiment the
    claim rests on comes from the full profile; otherwise ``not tested`` (a smoke run is
    shorter than the warm-up, so it can neither confirm nor refute a claim), with the
    profile shown (and for how many of the claim's runs, where some are full). A verdict
    on results that hold only some of their trials says so: provisional, and how many."""
    holds, measured = claim.check(shown)
    names = claim.experiments
    profiles = sorted({shown[n].profile for n in names})
    full = profiles == [DEFAULT_PROFILE]
    partial = [n for n in names if not shown[n].result.complete]
    # Where only some runs are full-profile, the verdict counts the others rather than
    # listing profiles: "full, smoke profile" read as if the full runs were untested too.
    smoke = sum(shown[n].profile != DEFAULT_PROFILE for n in names)
    where = (f"{', '.join(profiles)} profile" if smoke == len(names) else
             f"{'/'.join(p for p in profiles if p != DEFAULT_PROFILE)} profile for {smoke} of "
             f"the {len(names)} runs it compares")
    # What the rule gives on a smoke run is left out: beside "not tested" it read as a verdict.
    verdict = ("reproduced" if holds else "not reproduced") if full else f"not tested ({where})"
    if full and partial:
        # Where the claim compares runs, each partial one is named by the claim's label for
        # it (an experiment's name is for the status page, not for a reader of the verdict).
        stored = [f"{len(shown[n].result.trials)} of {shown[n].result.trials_declared}"
                  for n in partial]
        if len(names) == 1:
            counts = f"{stored[0]} trials"
        elif len(claim.labels) == len(names):
            label = dict(zip(names, claim.labels))
            parts = [f"{label[n]} has {k}" for n, k in zip(partial, stored)]
            counts = (", ".join(parts[:-1]) + " and " if len(parts) > 1 else "") + parts[-1] \
                + " trials"
        else:
            counts = (f"a compared run has {stored[0]} trials" if len(partial) == 1 else
                      f"{len(partial)} compared runs have {' and '.join(stored)} trials")
        verdict += f" (provisional: {counts})"
    return verdict, measured


def with_twins(shown: dict[str, Shown], twins: dict[str, str]) -> dict[str, Shown]:
    """The results with each named experiment's result swapped for its twin's: a claim
    decided on them reads the twins (the literal run, or the remedied agent) in its place."""
    return {**shown, **{n: shown[m] for n, m in twins.items()}}


def pinned_counts(claim: Claim, shown: dict[str, Shown]) -> str:
    """The actors pinned at a rail at the last test, per experiment of the claim: the first
    obstacle a verdict may be measuring instead of the claim (the evaluation's appendix A).
    Where the claim compares runs, each count is named by the claim's label for its run."""
    counts = [of_trials(pinned(shown[n].result), between="/") for n in claim.experiments]
    if len(counts) > 1 and len(claim.labels) == len(counts):
        counts = [f"{label}: {count}" for label, count in zip(claim.labels, counts)]
    return "; ".join(counts)


def reproduction_rows(shown: dict[str, Shown], twins: dict[str, str] | None = None) -> list[dict]:
    """One row per claim of the thesis: the claim with its setting, the rule, what was
    measured, the verdict (`decide`), the actors pinned at a rail, and at how many of the
    later half's kept evaluations the rule holds (`later_half_holds`). Where `twins` maps
    each of a claim's experiments to one in `shown` (the remedied agent's), a second row
    decides the claim on those."""
    rows = []
    for claim in CLAIMS:
        settings = [shown]
        if twins and all(twins.get(n) in shown for n in claim.experiments):
            settings.append(with_twins(shown, {n: twins[n] for n in claim.experiments}))
        for setting in settings:
            verdict, measured = decide(claim, setting)
            late, evaluations = later_half_holds(claim, setting)
            # No profile column: a "not tested" verdict names its profiles, and only the full
            # profile gives any other verdict.
            rows.append({"claim of the thesis": claim_label(claim, setting), "rule": claim.rule,
                         "measured": measured, "verdict": verdict,
                         "actors pinned at a rail": pinned_counts(claim, setting),
                         "rule holds in the later half":
                             f"at {late} of {evaluations} evaluations"})
    return rows


def reversed_in_later_half(claim: Claim, shown: dict[str, Shown]) -> tuple[int, int] | None:
    """(evaluations at which the rule holds, evaluations) where half or more of the later
    half's evaluations would reverse the claim's verdict, which then depends on where
    training stopped; else None. A tie counts: the later half then backs neither verdict.
    Only a verdict on full-profile results counts."""
    verdict, _ = decide(claim, shown)
    if not verdict.startswith(("reproduced", "not reproduced")):
        return None
    held, late = later_half_holds(claim, shown)
    agree = held if verdict.startswith("reproduced") else late - held
    return (held, late) if late and 2 * agree <= late else None


def reversal_note(figure: str, held: int, late: int) -> str:
    """A claim whose verdict the later half does not back, as a sentence lists it:
    "Figure 5.2 (its rule holds at 2 of 6)"."""
    named = f"Figure {figure}" if figure[:1].isdigit() else figure
    return f"{named} (its rule holds at {held} of {late})"


def reversed_later(shown: dict[str, Shown],
                   twins: dict[str, str] | None = None) -> list[tuple[Claim, int, int]]:
    """Each claim that `reversed_in_later_half` finds, with its two counts. With `twins`
    (as for `reproduction_rows`), each claim decided on its twins instead: the remedied
    agent's verdicts can rest on where training stopped as well."""
    found = []
    for claim in CLAIMS:
        if twins is None:
            found.append((claim, reversed_in_later_half(claim, shown)))
        elif all(twins.get(n) in shown for n in claim.experiments):
            setting = with_twins(shown, {n: twins[n] for n in claim.experiments})
            found.append((claim, reversed_in_later_half(claim, setting)))
    return [(claim, *counts) for claim, counts in found if counts]


def verdict_tally(rows: list[dict], remedied: list[dict] = ()) -> str:
    """The verdicts of `reproduction_rows` counted, as a sentence; `remedied`, the rows decided
    with both remedies, gets a sentence of its own. A provisional verdict (a result that holds
    only some of its trials) counts with its side, and apart too."""
    def counted(some, where):
        verdicts = [row["verdict"] for row in some]
        held, failed, untested = (sum(v.startswith(side) for v in verdicts) for side in
                                  ("reproduced", "not reproduced", "not tested"))
        return (f"{where}f the {len(some)} verdicts, {held} "
                f"{agree(held, 'reproduces', 'reproduce')} the thesis and "
                f"{failed} {agree(failed, 'does', 'do')} not"
                + (f"; {untested} {agree(untested, 'is', 'are')} not tested." if untested
                   else "."))
    sentence = counted(rows, "On the chosen setting, o" if remedied else "O") + (
        " " + counted(remedied, "With both remedies, o") if remedied else "")
    provisional = sum("(provisional" in row["verdict"] for row in [*rows, *remedied])
    if provisional == 0:
        return sentence + " None of these verdicts is provisional."
    if provisional == 1:
        return sentence + (" One verdict rests on part of its trials, and the table marks it "
                           "provisional.")
    # Never a sentence opening on a numeral: it reads as the end of the one before.
    return sentence + (f" Of these verdicts, {provisional} rest on part of their trials, and "
                       "the table marks them provisional.")


def differing_verdicts(rows: list[dict]) -> str:
    """Markdown: each claim whose verdict is "not reproduced" (provisional or not), with
    what the rule measured and what may explain it (`Claim.if_not`); then the claims not
    tested yet, by name."""
    if len(rows) != len(CLAIMS):
        raise ValueError(f"rows: expected one per claim ({len(CLAIMS)}), got {len(rows)}")
    differ = [f"- **{claim.text}**: {row['verdict']} ({row['measured']}). {claim.if_not}"
              for claim, row in zip(CLAIMS, rows) if row["verdict"].startswith("not reproduced")]
    untested = [claim.text for claim, row in zip(CLAIMS, rows)
                if row["verdict"].startswith("not tested")]
    parts = ["\n".join(differ) if differ else
             "No claim tested on full-profile results so far differs from the thesis."]
    if untested:
        parts.append(f"Not tested yet ({len(untested)} of {len(rows)}): "
                     + "; ".join(untested) + ".")
    return "\n\n".join(parts)


def outcome_sentence(shown: Shown) -> str:
    """What an experiment's stored trials do at the end and over the later half of
    training, as a sentence (the measures of `ddpg.book.measures`; the caption note says which
    profile and how many trials)."""
    result = shown.result
    outcomes = final_outcomes(result)
    n = len(outcomes["return"])
    late = late_balance_share(result)
    title = result.experiment.title[0].lower() + result.experiment.title[1:]
    return (f"With {title}, {int(outcomes['balances'].sum())} of {n} trials held the pole "
            f"through the last quarter of their last test episode (median final return "
            f"{whole(float(np.median(outcomes['return'])))}); over the later half of training "
            f"they held it in a median {np.median(late):.0%} of their stored test episodes "
            f"({late.min():.0%} to {late.max():.0%}). {shown.note}")


def comparable(variant: Shown, reference: Shown) -> FinalComparison | None:
    """The two results' final returns on one scale (`measures.compare_final_returns`), or
    None where they come from different profiles: other seeds, budgets and evaluations,
    whose numbers do not compare (a smoke run standing in for a full result)."""
    if variant.profile != reference.profile:
        return None
    return compare_final_returns(variant.result, reference.result)
