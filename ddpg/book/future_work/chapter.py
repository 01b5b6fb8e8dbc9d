"""What the chapter "The thesis's future work, run" computes: each hope's verdict, the
networks' parameter counts, and the final policies' scores on dm_control's own task
beside published ones. The chapter draws and words them; nothing here trains.
"""
from __future__ import annotations

import dataclasses
import json

import jax
import numpy as np

from ddpg.agents.networks import count_parameters
from ddpg.book.claims import Claim, decide, later_half_holds, reversed_in_later_half
from ddpg.book.future_work.claims import FUTURE_CLAIMS, HOPE_SIDES, REFERENCE, as_hope
from ddpg.book.glance import NOT_RUN
from ddpg.book.measures import trial_returns, unshifted_final_returns
from ddpg.book.results import DEFAULT_PROFILE, Shown
from ddpg.book.tables import whole
from ddpg.experiments import loading, throughput
from ddpg.training.train import make_agent

# Each section of the chapter: its figure's label, the runs it draws beside the
# reference, and the claims it decides (by their experiments' first name).
SECTIONS = {
    "fig-normalization": ("weight_norm", "layer_norm"),
    "fig-prioritized": ("prioritized_replay",),
    "fig-shared": ("shared_phi", "shared_phi_model_value"),
    "fig-reference-freed": ("baseline_freed",),
}


def section_claims(label: str) -> list[Claim]:
    """The claims whose figure is the section's (`Claim.anchor` ends in its label)."""
    return [c for c in FUTURE_CLAIMS if c.anchor.endswith("#" + label)]


SMOKE_ONLY = "only a smoke run so far, too short to measure"


def outcome(claim: Claim, shown: dict[str, Shown]) -> tuple[str, str]:
    """A future-work claim's verdict (`claims.decide`, the rule the thesis's own claims are
    decided by) and what was measured: "not run" where one of its experiments has no result
    shown. Where a smoke run stands in for one, it is "not run" too, as the summary's table
    of these hopes says (it reads full-length results only), and what its rule measured is
    left out: a p-value of a few thousand steps against a million would read as evidence."""
    if any(n not in shown for n in claim.experiments):
        return NOT_RUN, "no full-length result yet"
    if any(shown[n].profile != DEFAULT_PROFILE for n in claim.experiments):
        return NOT_RUN, SMOKE_ONLY
    verdict, measured = decide(claim, shown)
    return as_hope(verdict), measured


def verdict_parts(claim: Claim, shown: dict[str, Shown]) -> tuple[str, str]:
    """A section's lines for one claim, as (head, rest): the hope and its verdict; then what
    was measured, where the later half does not back the verdict that count, and
    where the rule does not hold, what may explain it (`Claim.if_not`). The book sets the
    head in bold, so that each verdict is found at a glance."""
    verdict, measured = outcome(claim, shown)
    rest = f" The rule gives {measured}."
    counts = None if verdict == NOT_RUN else reversed_in_later_half(claim, shown)
    if counts:
        rest += (f" Its rule holds at {counts[0]} of the {counts[1]} later-half evaluations, so "
                 "the verdict rests on where training stopped.")
    if verdict.startswith(HOPE_SIDES["not reproduced"]) and claim.if_not:
        rest += f" Why it may not hold, a hypothesis: {claim.if_not}"
    return f"{claim.text}: {verdict}.", rest


def verdict_sentence(claim: Claim, shown: dict[str, Shown]) -> str:
    """`verdict_parts` as one line of text."""
    return "".join(verdict_parts(claim, shown))


def claim_rows(shown: dict[str, Shown]) -> list[dict[str, str]]:
    """One row per future-work claim: the hope, its rule, what was measured, the verdict
    (`outcome`), and at how many of the later half's kept evaluations the rule holds
    (`later_half_holds`, as for the thesis's claims; empty where the hope is not run)."""
    rows = []
    for claim in FUTURE_CLAIMS:
        verdict, measured = outcome(claim, shown)
        late = ""
        if verdict != NOT_RUN:
            held, evaluations = later_half_holds(claim, shown)
            late = f"at {held} of {evaluations} evaluations"
        rows.append({"the hope": claim.text, "rule": claim.rule, "measured": measured,
                     "verdict": verdict, "rule holds in the later half": late})
    return rows


def fragile_hopes(shown: dict[str, Shown]) -> list[tuple[Claim, int, int]]:
    """Each hope with full-length results whose verdict half or more of the later half's
    evaluations would reverse (`reversed_in_later_half`), with its two counts."""
    found = []
    for claim in FUTURE_CLAIMS:
        if outcome(claim, shown)[0] != NOT_RUN:
            counts = reversed_in_later_half(claim, shown)
            if counts:
                found.append((claim, *counts))
    return found


@dataclasses.dataclass(frozen=True)
class Parameters:
    """An agent's parameters by network, read from its initialised state."""

    actor: int
    critic: int
    shared: int  # the layer phi under both, 0 where there is none

    @property
    def total(self) -> int:
        return self.actor + self.critic + self.shared


def parameters(shown: Shown) -> Parameters:
    e = shown.result.experiment
    state = make_agent(e.agent, e.task).init(jax.random.PRNGKey(0))
    phi = getattr(state, "phi", None)
    return Parameters(count_parameters(state.actor), count_parameters(state.critic),
                      count_parameters(phi) if phi is not None else 0)


def parameter_rows(named: list[tuple[str, Shown]]) -> list[dict[str, str]]:
    """Per run: its actor's and critic's own parameters, the shared layer's, the total,
    and the total beside the first run's (the reference)."""
    counts = [(label, parameters(s)) for label, s in named]
    first = counts[0][1].total
    return [{"run": label, "actor": f"{p.actor:,}", "critic (heads included)": f"{p.critic:,}",
             "shared layer": f"{p.shared:,}" if p.shared else "none", "total": f"{p.total:,}",
             "beside the reference": f"{p.total / first - 1:+.1%}"} for label, p in counts]


def _native_by_trial(shown: Shown) -> dict[int, float]:
    """Per trial scored, the median return of its final policy over its episodes on
    dm_control's cartpole.swingup (`ddpg.experiments.scoring`)."""
    scores = loading.swingup_scores(shown.result.experiment.name, shown.profile)
    return {t: float(np.median(scores[t])) for t in sorted(scores)}


def native_scores(shown: Shown) -> np.ndarray:
    """Per trial (in order), its median score on cartpole.swingup (`_native_by_trial`)."""
    return np.array(list(_native_by_trial(shown).values()))


def native_minus_final(shown: Shown) -> np.ndarray:
    """Per trial scored, its median score on cartpole.swingup (`native_scores`) minus its
    final test return, where the chosen setting is the suite's own task: what new starts
    and 10 episodes change, measured."""
    final = trial_returns(shown.result)[:, -1]
    index = {t: i for i, t in enumerate(shown.result.trials)}
    return np.array([score - float(final[index[t]])
                     for t, score in _native_by_trial(shown).items() if t in index])


def median_gap(shown: Shown) -> float | None:
    """The median over scored trials of `native_minus_final`'s size; None where no trial of
    the run is scored."""
    gaps = np.abs(native_minus_final(shown))
    return float(np.median(gaps)) if len(gaps) else None


def published_range() -> tuple[float, float]:
    """The lowest and highest published mean score (PUBLISHED's "801 ± 57")."""
    means = [float(score.split("±")[0]) for _, score, _, _ in PUBLISHED]
    return min(means), max(means)


def native_rows(named: list[tuple[str, Shown]], same_task: bool = False) -> list[dict[str, str]]:
    """Per run: the trials scored, their median, worst and best median score on
    cartpole.swingup. Where the runs train on the suite's own task (`same_task`), also how
    far a trial's score lies from its final test return (the median over trials of
    `native_minus_final`'s size): a policy that depends on where an episode starts scores
    far from its one test episode."""
    rows = []
    for label, s in named:
        per_trial = native_scores(s)
        rows.append({"run": label, "profile": s.profile, "trials": str(len(per_trial)),
                     "median over trials": whole(float(np.median(per_trial))),
                     "worst trial": whole(float(per_trial.min())),
                     "best trial": whole(float(per_trial.max()))})
        if same_task:
            gap = median_gap(s)
            rows[-1]["gap to the final return"] = "" if gap is None else f"{gap:.1f}"
    return rows


# Published scores on dm_control's cartpole.swingup from the state, for scale: cited, not
# produced here (the issue that added this chapter gives the sources).
PUBLISHED = (
    ("DDPG (Spinning Up), 256-256 networks", "801 ± 57", "500k",
     "mean ± std over the 8 seeds of the Spinning Up logs in GitHub LQNew/Continuous_Control_Benchmark"),
    ("TD3 (Spinning Up), 256-256 networks", "854 ± 16", "500k",
     "mean ± std over the 8 seeds of the same logs"),
    ("SAC from the state", "835 ± 22", "100k", "Laskin et al. (2020, CURL), benchmark table"),
)


def published_rows() -> list[dict[str, str]]:
    return [{"agent": a, "score": s, "steps": n, "source": src} for a, s, n, src in PUBLISHED]


def speed_rows(names: list[tuple[str, str]]) -> tuple[list[dict[str, str]], str]:
    """Per (label, experiment): its seed-steps per second and the ratio to the reference's,
    from the newest record of benchmarks/variant_throughput.py; and the processor it ran on.
    ([], "") where no record is stored."""
    records = []
    for path in throughput.RESULTS.glob("variants_*.json"):
        try:
            records.append(json.loads(path.read_text()))
        except (OSError, ValueError):
            continue
    if not records:
        return [], ""
    rec = max(records, key=lambda r: r.get("finished") or "")
    rates = rec["seed_steps_per_s"]
    reference = rates[rec["reference"]]
    rows = [{"run": label, "seed-steps per second": whole(rates[name]),
             "beside the reference": f"{rates[name] / reference:.2f}x"}
            for label, name in names if name in rates]
    device = rec.get("device") or {}
    return rows, f"{device.get('cpu_count', '?')}-core {device.get('cpu', device.get('device_kind', '?'))}"


def best_variant(named: list[tuple[str, Shown]]) -> tuple[str, float]:
    """The run (label) with the highest median native score, and that median."""
    medians = [(label, float(np.median(native_scores(s)))) for label, s in named]
    return max(medians, key=lambda m: m[1])


def native_reversals(shown: dict[str, Shown]) -> list[tuple[Claim, float, float, float, float]]:
    """Each claim whose first two runs cartpole.swingup orders the other way from their
    final returns: (claim, both median final returns, both median suite scores), the
    claim's own run first. A rule reads the chosen setting's last tests; a reader comparing
    with published scores reads the suite, and should know where the two disagree. Only
    runs of the book's profile with scored trials count."""
    found = []
    for claim in FUTURE_CLAIMS:
        pair = claim.experiments[:2]
        if len(pair) < 2 or any(n not in shown or shown[n].profile != DEFAULT_PROFILE
                                for n in pair):
            continue
        scores = [native_scores(shown[n]) for n in pair]
        if any(len(s) == 0 for s in scores):
            continue
        finals = [float(np.median(unshifted_final_returns(shown[n].result))) for n in pair]
        natives = [float(np.median(s)) for s in scores]
        if (finals[0] - finals[1]) * (natives[0] - natives[1]) < 0:
            found.append((claim, *finals, *natives))
    return found


__all__ = ["PUBLISHED", "Parameters", "REFERENCE", "SECTIONS", "best_variant", "claim_rows",
           "native_reversals", "native_rows", "native_scores", "outcome", "parameter_rows",
           "parameters", "published_rows", "section_claims", "speed_rows", "verdict_sentence"]

