"""What the book shows of the task's own objective, of the bridge to Table 4.1 and of the
pilot curves that choose the task setting.

Both read stored results only: the analysis through `ddpg.experiments.load_analysis`,
the bridge's experiments through `ddpg.experiments.load_stored` (a point not yet run is reported as such,
never run from a chapter: the bridge takes hours on a CPU).
"""
from __future__ import annotations

import dataclasses
import warnings
from typing import NamedTuple

import numpy as np

from ddpg.config import DDPGConfig
from ddpg.formatting import signed_whole, whole
from ddpg.measures import final_outcomes, late_balance_share, trial_returns, turns_over_top
from ddpg.experiments import (DamagedResult, ExperimentResult, Registry, load_registry,
                              load_stored)
from ddpg.registry import PAIR_JOIN, Experiment
from ddpg.significance import rank_sum_p
from tasks import objective
from tasks.rewards import reward_parameters

LEARNED_RETURN = 400.0  # a swing-up reward test return above this: swung up and held a while


# --- the objective -------------------------------------------------------------------------

class Verdict(NamedTuple):
    control_timestep: float
    reward: str
    params: dict
    discount: float
    swing_up: float      # best return found among swing-ups (a lower bound)
    never_up: float      # best return found among policies that never come up
    hanging: float       # return of hanging still

    @property
    def asks_for_swing_up(self) -> bool:
        return bool(self.swing_up > self.never_up)

    @property
    def label(self) -> str:
        return objective.Setting(self.reward, self.params, self.discount).label


def verdicts(result: dict) -> list[Verdict]:
    """One verdict per (control step, reward, discount) of a reward_objective result."""
    spec = result["analysis"]
    out = []
    for d, step in enumerate(spec.control_timesteps):
        for r, (reward, params) in enumerate(spec.rewards):
            for g, gamma in enumerate(spec.discounts):
                up, down = result["returns"][d, r, g]
                out.append(Verdict(step, reward, dict(params), gamma, float(up), float(down),
                                   float(result["hanging_still"][d, r, g])))
    return out


def spin_weight(v: Verdict) -> float | None:
    """The handcrafted reward's spin weight (None for another reward)."""
    if v.reward != "handcrafted":
        return None
    return float(v.params.get("spin_cost", reward_parameters("handcrafted")["spin_cost"]))


def critical_spin_weight(result: dict, control_timestep: float, discount: float) -> float | None:
    """The largest spin weight of the sweep at which the swing-up still beats staying
    down (None if it never does)."""
    feasible = [spin_weight(v) for v in verdicts(result)
                if spin_weight(v) is not None and v.control_timestep == control_timestep
                and v.discount == discount and v.asks_for_swing_up]
    return max(feasible) if feasible else None


def thesis_reward_verdict(result: dict, control_timestep: float, discount: float = 0.99) -> Verdict:
    default = reward_parameters("handcrafted")["spin_cost"]
    for v in verdicts(result):
        if (v.control_timestep == control_timestep and v.discount == discount
                and spin_weight(v) == default):
            return v
    raise ValueError(f"the analysis has no thesis reward at {control_timestep} s, gamma {discount}")


def objective_finding(result: dict, discount: float = 0.99) -> str:
    """What the objective asks of the thesis's reward at the finest and the coarsest control
    step of the analysis, and the critical spin weight at the finest, as sentences."""
    steps = result["analysis"].control_timesteps
    fine, coarse = min(steps), max(steps)
    at_fine, at_coarse = thesis_reward_verdict(result, fine, discount), \
        thesis_reward_verdict(result, coarse, discount)
    critical = critical_spin_weight(result, fine, discount)
    return (f"At dm_control's {fine:g} s step and a discount of {discount:g} per step, the "
            "thesis's reward "
            f"{'asks for the swing-up' if at_fine.asks_for_swing_up else 'asks the pole to stay down'}: "
            f"the best swing-up found scores {whole(at_fine.swing_up)}, the best policy that "
            f"never comes up {whole(at_fine.never_up)}. "
            + ("No swept spin weight makes the swing-up the optimum there. " if critical is None
               else f"Lowering the spin weight to {critical:g} makes the swing-up the optimum. ")
            + f"At a {coarse:g} s step the thesis's own reward "
            f"{'asks for the swing-up' if at_coarse.asks_for_swing_up else 'still asks to stay down'} "
            f"({whole(at_coarse.swing_up)} against {whole(at_coarse.never_up)}).")


def verdict_table(result: dict):
    import pandas as pd

    rows = [{"control step (s)": f"{v.control_timestep:g}", "reward": v.label.rsplit(", gamma", 1)[0],
             "gamma": f"{v.discount:g}", "best swing-up": f"{v.swing_up:.1f}",
             "best staying down": f"{v.never_up:.1f}", "hanging still": f"{v.hanging:.1f}",
             "the objective asks for": "swing-up" if v.asks_for_swing_up else "staying down"}
            for v in verdicts(result)]
    return pd.DataFrame(rows).set_index(["control step (s)", "reward", "gamma"])


def objective_figure(result: dict):
    """Best return of each class against the handcrafted reward's spin weight, one panel
    per control step and discount."""
    import matplotlib.pyplot as plt

    spec = result["analysis"]
    fig, axes = plt.subplots(len(spec.discounts), len(spec.control_timesteps),
                             figsize=(3.3 * len(spec.control_timesteps), 2.6 * len(spec.discounts)),
                             squeeze=False)
    vs = [v for v in verdicts(result) if spin_weight(v) is not None]
    for d, step in enumerate(spec.control_timesteps):
        for g, gamma in enumerate(spec.discounts):
            ax = axes[g, d]
            mine = sorted((v for v in vs if v.control_timestep == step and v.discount == gamma),
                          key=spin_weight)
            w = [spin_weight(v) for v in mine]
            ax.plot(w, [v.swing_up for v in mine], "o-", color="tab:green", label="best swing-up")
            ax.plot(w, [v.never_up for v in mine], "s--", color="tab:red", label="best staying down")
            ax.set_title(f"{step:g} s per step, gamma {gamma:g}", fontsize=9)
            ax.set_xlabel("spin weight (thesis: 0.2)", fontsize=8)
            ax.set_ylabel("discounted return", fontsize=8)
            ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def trajectories_figure(result: dict, reward_index: int = 0, discount_index: int = 0):
    """The pole angle of the best sequence of each class, per control step."""
    import matplotlib.pyplot as plt

    spec = result["analysis"]
    fig, axes = plt.subplots(1, len(spec.control_timesteps), figsize=(3.6 * len(spec.control_timesteps), 2.6),
                             squeeze=False, sharey=True)
    for d, step in enumerate(spec.control_timesteps):
        ax = axes[0, d]
        states = result[f"states_{d}"][reward_index, discount_index]  # (classes, H, 4)
        time = np.arange(states.shape[1]) * step
        for c, (klass, colour) in enumerate(zip(objective.CLASSES, ("tab:green", "tab:red"))):
            # |s1| / pi: 0 upright, 1 hanging, with no wrap to draw across.
            angle = np.abs(states[c, :, 1].astype(float)) / np.pi
            ax.plot(time, angle, color=colour, lw=1, label=klass.replace("_", " "))
        ax.set_title(f"{step:g} s per step", fontsize=9)
        ax.set_xlabel("time (s)", fontsize=8)
    axes[0, 0].set_ylabel("$|s_1| / \\pi$ (0: upright)", fontsize=8)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return fig


# --- the bridge ----------------------------------------------------------------------------

class BridgeRow(NamedTuple):
    side: str
    change: str | None
    experiment: str
    result: ExperimentResult | None
    problem: str | None = None  # what is wrong with a damaged stored result

    @property
    def changes(self) -> tuple[str, ...]:
        """The changes made at this point: none at an end, two for a declared pair."""
        return tuple(self.change.split(PAIR_JOIN)) if self.change else ()


def bridge_rows(name: str = "bridge", profile: str = "pilot",
                registry: Registry | None = None) -> list[BridgeRow]:
    """Every point of a bridge with its stored result (None where not run yet or damaged)."""
    registry = registry or load_registry()
    rows = []
    for p in registry.bridges[name]:
        try:
            rows.append(BridgeRow(p.side, p.change, p.experiment,
                                  load_stored(p.experiment, profile, registry)))
        except DamagedResult as damage:
            rows.append(BridgeRow(p.side, p.change, p.experiment, None, damage.short))
    return rows


def _trial_counts(rows: list[BridgeRow], label, unit: str = "") -> str:
    """"LABEL k of n, ..." for stored points: how many of its declared trials each holds."""
    return ", ".join(f"{label(r)} {len(r.result.trials)} of {r.result.trials_declared}{unit}"
                     for r in rows)


def bridge_status(rows: list[BridgeRow]) -> str:
    """How far the bridge has run: how many points hold all their trials, some, or none
    (damaged counted apart)."""
    full = [r for r in rows if r.result is not None and r.result.complete]
    some = [r for r in rows if r.result is not None and not r.result.complete]
    damaged = [r for r in rows if r.result is None and r.problem]
    if len(full) == len(rows):
        return f"All {len(rows)} points of the bridge have all their trials stored"
    counts = [f"{len(full)} of the bridge's {len(rows)} points have all their trials stored"]
    if some:
        counts.append(f"{len(some)} {'has' if len(some) == 1 else 'have'} some of them "
                      f"({_trial_counts(some, lambda r: r.experiment)})")
    if damaged:
        counts.append(f"{len(damaged)} {'is' if len(damaged) == 1 else 'are'} damaged")
    unrun = len(rows) - len(full) - len(some) - len(damaged)
    if unrun:
        counts.append(f"{unrun} {'has' if unrun == 1 else 'have'} not run yet")
    return "So far " + ", ".join(counts[:-1]) + (" and " if len(counts) > 1 else "") + counts[-1]


def learning_measures(result: ExperimentResult) -> dict:
    """Per trial: final test return, and the first evaluation step above LEARNED_RETURN
    (nan if never)."""
    returns = trial_returns(result)  # (trials, evaluations)
    above = returns > LEARNED_RETURN
    first = np.where(above.any(1), result.eval_steps[np.argmax(above, 1)].astype(float), np.nan)
    return {"final": returns[:, -1], "first_above": first, "learned": returns[:, -1] > LEARNED_RETURN}


def steps_to_learn(result: ExperimentResult) -> float:
    """The median over trials of the step at which a trial first tests above LEARNED_RETURN,
    a trial that never does counting as beyond the budget (inf). Unlike a median over the
    trials that passed, it cannot make a point that leaves most trials stuck look fast: with
    half its trials stuck or more, the point is beyond the budget."""
    first = learning_measures(result)["first_above"]
    return float(np.median(np.where(np.isfinite(first), first, np.inf)))


def _steps_text(steps: float) -> str:
    return "beyond the budget" if np.isinf(steps) else f"{steps:,.0f} steps"


def slowdown_sentence(end: BridgeRow, points: list[BridgeRow]) -> str:
    """How much later than the stock end each of its points' trials first pass the
    threshold (by `steps_to_learn`), slowest first, with the factor where both get there
    within the budget."""
    base = steps_to_learn(end.result)
    spacing = int(np.diff(end.result.eval_steps[:2])[0]) if len(end.result.eval_steps) > 1 else 0
    timed = sorted(((steps_to_learn(r.result), r.change) for r in points), reverse=True)
    parts = [f"{change} {_steps_text(steps)}"
             + (f" (x{steps / base:.1f})" if np.isfinite(steps) and np.isfinite(base) and base > 0
                else "") for steps, change in timed]
    return (f"By the median step at which a trial first tests above the threshold (a trial "
            f"that never does counts as beyond the budget; tests every {spacing:,} steps), the "
            f"stock end gets there at {_steps_text(base)}, and with one Table 4.1 value, slowest "
            f"first: " + ", ".join(parts) + ".")


def bridge_findings(rows: list[BridgeRow]) -> str:
    """What the bridge's stored points say so far, as sentences built from them: at the
    Table 4.1 end, which single stock value (if any) makes it learn and which moves the
    returns most; at the stock end, which single Table 4.1 value breaks learning and how much
    each slows it."""
    def median(row):
        return float(np.median(learning_measures(row.result)["final"]))

    def learned(row):
        m = learning_measures(row.result)["learned"]
        return int(m.sum()), len(m)

    def ends(side):  # the end, and its single changes (run, and declared)
        end = next((r for r in rows if r.side == side and r.change is None and r.result), None)
        points = [r for r in rows if r.side == side and len(r.changes) == 1 and r.result is not None]
        total = len([r for r in rows if r.side == side and len(r.changes) == 1])
        return end, points, total

    def partly(points):  # which of the points run so far hold only some of their trials
        partial = [r for r in points if not r.result.complete]
        if not partial:
            return ""
        return (f" ({len(partial)} of them only partly: "
                f"{_trial_counts(partial, lambda r: r.change, ' trials')})")

    parts = []
    end, points, total = ends("thesis")
    if end is not None and points:
        learners = [r for r in points if learned(r)[0] > 0]
        best = max(points, key=median)
        text = (f"At the Table 4.1 end (median final return {whole(median(end))}, "
                f"{learned(end)[0]} of {learned(end)[1]} trials learned), {len(points)} of the "
                f"{total} single stock values have run{partly(points)}. ")
        if learners:
            text += "With " + ", ".join(
                f"{r.change} back at its stock value {learned(r)[0]} of {learned(r)[1]} trials "
                f"learned" for r in learners) + ". "
        else:
            text += "None of them alone makes a trial learn within the budget. "
        text += (f"The largest change in the median comes from undoing {best.change} "
                 f"({whole(median(best))}, {signed_whole(median(best) - median(end))}; rank-sum "
                 f"p = {p_against_end(rows, best):.2f} against the end's final returns).")
        for pair in (r for r in rows if len(r.changes) == 2 and r.result is not None):
            text += (f" With {' and '.join(pair.changes)} undone together, {learned(pair)[0]} "
                     f"of {learned(pair)[1]} trials learned (median {whole(median(pair))}).")
        parts.append(text)
    end, points, total = ends("stock")
    if end is not None:
        text = (f"At the stock end {learned(end)[0]} of {learned(end)[1]} trials learned "
                f"(median {whole(median(end))})")
        if points:
            breakers = [r for r in points if median(r) <= LEARNED_RETURN]
            text += (f"; of the {len(points)} of {total} single Table 4.1 values run there"
                     f"{partly(points)}, "
                     + (", ".join(f"{r.change} (median {whole(median(r))}, p = "
                                  f"{p_against_end(rows, r):.2f})" for r in breakers)
                        + (" brings" if len(breakers) == 1 else " bring")
                        + " the median below the threshold" if breakers
                        else "none brings the median below the threshold"))
        text += "."
        if points:
            text += " " + slowdown_sentence(end, points)
        parts.append(text)
    if not parts:
        return "No point of the bridge has run yet."
    return " ".join(parts)


def end_of(rows: list[BridgeRow], row: BridgeRow) -> BridgeRow | None:
    """The end a point of the bridge is changed from, where it has run (None for an end)."""
    if not row.change:
        return None
    return next((r for r in rows if r.side == row.side and not r.change and r.result), None)


def p_against_end(rows: list[BridgeRow], row: BridgeRow) -> float | None:
    """The exact rank-sum p-value of a point's final returns against its end's (None for
    an end, or where either has not run)."""
    end = end_of(rows, row)
    if end is None or row.result is None:
        return None
    return rank_sum_p(learning_measures(row.result)["final"], learning_measures(end.result)["final"])


FIRST_ABOVE = "steps to a test return above the threshold"  # the bridge table's column


def bridge_table(rows: list[BridgeRow]):
    """One row per point of the bridge, with its end, its change and, where it has run, its
    learning measures and p-value against its end."""
    import pandas as pd

    table = []
    for row in rows:
        where = "stock end" if row.side == "stock" else "Table 4.1 end"
        values = "stock values" if len(row.changes) > 1 else "stock value"
        what = (f"+ {row.change}" if row.side == "stock" else f"- {row.change} ({values})") \
            if row.change else "(itself)"
        entry = {"end": where, "change": what}
        if row.result is None:
            entry.update({"trials": f"damaged ({row.problem})" if row.problem else "not run yet",
                          "learned": "", "median final return": "",
                          FIRST_ABOVE: "", "p against its end": ""})
        else:
            m = learning_measures(row.result)
            passed = np.isfinite(m["first_above"])
            declared = row.result.trials_declared
            entry.update({"trials": str(len(m["final"])) if row.result.complete
                          else f"{len(m['final'])} of {declared}",
                          "learned": f"{int(m['learned'].sum())} of {len(m['learned'])}",
                          "median final return": whole(np.median(m["final"])),
                          # Over the trials that passed, which a trial that fell back
                          # again counts in but "learned" does not: say how many they are.
                          FIRST_ABOVE: f"{np.median(m['first_above'][passed]):,.0f} (median of "
                          f"{int(passed.sum())} of {len(passed)})" if passed.any() else "never"})
        p = p_against_end(rows, row)
        entry["p against its end"] = "" if p is None else f"{p:.2f}"
        table.append(entry)
    return pd.DataFrame(table).set_index(["end", "change"])


def bridge_figure(rows: list[BridgeRow]):
    """Median final return (bars) and each trial (dots) of every point run so far."""
    import matplotlib.pyplot as plt

    done = [r for r in rows if r.result is not None]
    fig, ax = plt.subplots(figsize=(7.0, 0.35 * max(len(done), 2) + 1.0))
    for i, row in enumerate(done):
        m = learning_measures(row.result)
        colour = "tab:green" if row.side == "stock" else "tab:purple"
        ax.barh(i, np.median(m["final"]), color=colour, alpha=0.35)
        ax.plot(m["final"], np.full(len(m["final"]), i), "o", color=colour, ms=3)
    labels = [(("stock + " if r.side == "stock" else "Table 4.1 - ") + r.change) if r.change
              else ("stock end" if r.side == "stock" else "Table 4.1 end") for r in done]
    ax.set_yticks(range(len(done)), labels, fontsize=7)
    ax.axvline(LEARNED_RETURN, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("test return at the end of the budget (dm_control's swing-up reward)", fontsize=8)
    ax.invert_yaxis()
    fig.tight_layout()
    return fig


def _point_label(row: BridgeRow) -> str:
    if row.change:
        return ("stock + " if row.side == "stock" else "Table 4.1 - ") + row.change
    return "stock end" if row.side == "stock" else "Table 4.1 end"


def critic_estimates(result: ExperimentResult) -> tuple[np.ndarray, np.ndarray]:
    """The steps at which each training chunk ended and, per chunk, the median over trials
    of the critic's mean Q on its minibatches (nan while the warm-up stores transitions)."""
    q = result.metrics["metric_q_mean"]  # (trials, chunks)
    steps = result.eval_steps[1:q.shape[1] + 1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # chunks all in the warm-up: nan
        return steps, np.nanmedian(q, axis=0)


def bridge_curves(rows: list[BridgeRow], change: str = "critic_l2"):
    """Over training, for the two ends and the points that move `change`: the median test
    return (left) and the median of the critic's mean estimate Q (right)."""
    import matplotlib.pyplot as plt

    chosen = [r for r in rows if r.result is not None and (not r.changes or change in r.changes)]
    fig, (left, right) = plt.subplots(1, 2, figsize=(8.0, 3.0))
    for row in chosen:
        with_it = (row.side == "stock") == (change in row.changes)
        style = dict(color="tab:green" if row.side == "stock" else "tab:purple",
                     ls="--" if with_it else ":" if len(row.changes) > 1 else "-",
                     lw=1.2, label=_point_label(row))
        left.plot(row.result.eval_steps, np.median(trial_returns(row.result), axis=0), **style)
        right.plot(*critic_estimates(row.result), **style)
    left.axhline(LEARNED_RETURN, color="0.5", lw=0.8, ls=":")
    left.set_ylabel("median test return", fontsize=8)
    right.set_ylabel("median of the critic's mean Q", fontsize=8)
    for ax in (left, right):
        ax.xaxis.set_major_formatter(plt.FuncFormatter(lambda x, _: f"{x / 1000:.0f}k"))
        ax.set_xlabel("environment steps", fontsize=8)
        ax.tick_params(labelsize=7)
    left.legend(fontsize=7)
    fig.tight_layout()
    return fig


def critic_l2_finding(rows: list[BridgeRow], change: str = "critic_l2") -> str:
    """A sentence on the critic's estimates with and without `change`, at each end where
    both points have run, built from the stored metrics."""
    parts = []
    for side, with_it, without in (("thesis", None, change), ("stock", change, None)):
        a = next((r for r in rows if r.side == side and r.change == with_it and r.result), None)
        b = next((r for r in rows if r.side == side and r.change == without and r.result), None)
        if a is None or b is None:
            continue
        qa, qb = critic_estimates(a.result)[1][-1], critic_estimates(b.result)[1][-1]
        ra = np.median(trial_returns(a.result)[:, -1])
        rb = np.median(trial_returns(b.result)[:, -1])
        end = "the Table 4.1 end" if side == "thesis" else "the stock end"
        parts.append(f"at {end}, the critic's median mean estimate at the end of the budget "
                     f"is {qa:.1f} with the L2 and {qb:.1f} without it (median final returns "
                     f"{whole(ra)} and {whole(rb)})")
    if not parts:
        return ""
    return "Measured on the stored runs, " + "; ".join(parts) + "."


# --- the pilot curves ---------------------------------------------------------------------

# The candidate task settings for the thesis's experiments, in order of preference: the
# thesis's reward at the author's own 0.05 s step, the handcrafted reward at the largest
# feasible spin weight, and the sparse reward of Figure 5.9. Then the deviations: a
# candidate run with the one Table 4.1 setting the bridge names as what stops learning.
PILOTS = ("pilot_thesis_reward_0.05s", "pilot_spin_feasible", "sparse_k4_warmup100k")
DEVIATION_PILOTS = ("pilot_thesis_reward_0.05s_no_critic_l2", "pilot_swingup_no_critic_l2")
# A setting counts as learned when at least half of its trials hold the pole up at the
# end (the last quarter of the last test episode), with at least this many declared.
PILOT_MIN_TRIALS = 3


class PilotRow(NamedTuple):
    experiment: Experiment
    result: ExperimentResult | None
    problem: str | None = None  # what is wrong with a damaged stored result
    deviation: bool = False

    @property
    def outcomes(self) -> dict | None:
        """Per trial at the end: return, swung up, held (`ddpg.measures.final_outcomes`)."""
        return None if self.result is None else final_outcomes(self.result)

    @property
    def verdict(self) -> str | None:
        """"learns" when at least half of the declared trials (PILOT_MIN_TRIALS or more)
        hold the pole up at the end, "fails" when not; None while the trials still missing
        could change that. So a partial result is settled early only where every missing
        trial holding, or none, would give the same verdict."""
        declared = len(self.experiment.run.seeds)
        if declared < PILOT_MIN_TRIALS:
            return "fails"
        if self.result is None:
            return None
        held = int(self.outcomes["balances"].sum())
        missing = len(set(self.experiment.run.seeds) - set(self.result.trials))
        if 2 * held >= declared:
            return "learns"
        if 2 * (held + missing) < declared:
            return "fails"
        return None

    @property
    def learns(self) -> bool:
        return self.verdict == "learns"


def pilot_rows(profile: str = "pilot", registry: Registry | None = None) -> list[PilotRow]:
    """Every pilot setting (PILOTS, then DEVIATION_PILOTS) with its stored result."""
    registry = registry or load_registry()
    rows = []
    for name in PILOTS + DEVIATION_PILOTS:
        experiment = registry.resolve(name, profile)
        deviation = name in DEVIATION_PILOTS
        try:
            rows.append(PilotRow(experiment, load_stored(name, profile, registry), None, deviation))
        except DamagedResult as damage:
            rows.append(PilotRow(experiment, None, damage.short, deviation))
    return rows


def hanging_return(analysis: dict, task) -> float | None:
    """What hanging still scores over the task's episode, undiscounted, from the
    reward_objective analysis (None when the analysis has no such setting)."""
    verdict = verdict_for(analysis, task, 1.0)
    return None if verdict is None else verdict.hanging


def _differs_from_table_4_1(experiment: Experiment) -> str:
    """The agent's fields that differ from Table 4.1's (the DDPG defaults), as text."""
    table = DDPGConfig()
    changed = [f"{f.name} {getattr(experiment.agent, f.name)!r}" for f in dataclasses.fields(table)
               if getattr(experiment.agent, f.name) != getattr(table, f.name)]
    return ", ".join(changed) or "nothing"


def pilot_table(rows: list[PilotRow]):
    import pandas as pd

    from ddpg import budgets

    table = []
    for row in rows:
        task = row.experiment.task
        entry = {"experiment": row.experiment.name,
                 "reward": f"{task.reward} {dict(task.reward_params) or ''}".strip(),
                 "control step (s)": f"{task.control_timestep:g}",
                 "episode (steps)": task.episode_length,
                 "Table 4.1 but": _differs_from_table_4_1(row.experiment) if row.deviation else ""}
        if row.result is None:
            entry.update({"trials": f"damaged ({row.problem})" if row.problem else "not run yet",
                          "median final return": "", "swing up / hold at the end": "",
                          "turns over the top at the end": "", "held in the later half": "",
                          "the curve": ""})
        else:
            o, stored = row.outcomes, row.result
            n = len(o["return"])
            curve = budgets.settling(stored.eval_steps, trial_returns(stored),
                                     row.experiment.agent.warmup_steps)
            entry.update({"trials": str(n) if stored.complete else f"{n} of {stored.trials_declared}",
                          "median final return": whole(np.median(o["return"])),
                          "swing up / hold at the end": f"{int(o['swings_up'].sum())} / "
                                                        f"{int(o['balances'].sum())} of {n}",
                          # Per trial, in its last test episode: a pole brought up and not
                          # held either falls back or spins (measures.turns_over_top).
                          "turns over the top at the end": ", ".join(
                              str(turns_over_top(t)) for t in stored.test_trajectories[:, -1]),
                          # The final episode is one per trial: how often each trial held
                          # the pole in its stored episodes of the later half of training.
                          "held in the later half": ", ".join(
                              f"{share:.0%}" for share in late_balance_share(stored)),
                          "the curve": curve.sentence()})
        table.append(entry)
    columns = ["experiment", "reward", "control step (s)", "episode (steps)", "Table 4.1 but",
               "trials", "median final return", "swing up / hold at the end",
               "turns over the top at the end", "held in the later half", "the curve"]
    return pd.DataFrame(table)[columns].set_index("experiment")


def trials_phrase(result: ExperimentResult) -> str:
    """'10 trials', or 'the 4 trials run so far (of 10)' for a partial result."""
    n = len(result.trials)
    return (f"{n} trials" if result.complete
            else f"the {n} trials run so far (of {result.trials_declared})")


def pilot_findings(rows: list[PilotRow], analysis: dict | None) -> str:
    """Per pilot that has run: how many trials swing up and hold the pole at the end, beside
    what hanging still scores there."""
    parts = []
    for row in rows:
        if row.result is None:
            continue
        o, experiment = row.outcomes, row.experiment
        n = len(o["return"])
        hanging = None if analysis is None else hanging_return(analysis, experiment.task)
        title = experiment.title[0].lower() + experiment.title[1:]
        trials = trials_phrase(row.result)
        parts.append(
            f"With {title}, {int(o['swings_up'].sum())} of {trials} swing the pole up "
            f"at the end of {experiment.run.total_steps:,} steps and {int(o['balances'].sum())} "
            f"hold it (median final test return {whole(np.median(o['return']))}"
            + ("" if hanging is None else f"; hanging still scores {whole(hanging)}") + ").")
    return " ".join(parts) or "No pilot setting has run yet."


# The critic's estimate and hanging still's worth count as agreeing within this fraction
# of the latter (or of 1, where hanging still earns about nothing).
HANGING_Q_TOLERANCE = 0.1


def replay_value_of_constant_reward(reward: float, episode_length: int, discount: float,
                                    time_limit: str) -> float:
    """What an exact critic averages over a replay memory of episodes that earn `reward` at
    every step, each step sampled equally. With the time limit terminal (the author's
    memory) the value k steps before the end is r (1 - g^k) / (1 - g); bootstrapped at the
    limit, it is r / (1 - g) at every step."""
    if time_limit == "bootstrap":
        if discount >= 1.0:
            raise ValueError("discount: a bootstrapped time limit needs a discount < 1")
        return reward / (1.0 - discount)
    k = np.arange(1, episode_length + 1)
    to_go = k if discount == 1.0 else (1.0 - discount ** k) / (1.0 - discount)
    return float(reward * to_go.mean())


def verdict_for(analysis: dict, task, discount: float) -> Verdict | None:
    """The analysis's verdict for the task's reward and control step at `discount` (None
    if it has none). Parameters are compared with their defaults filled in: a task that
    spells out a default is the same reward as one that leaves it out."""
    def full(reward, params):
        return {**reward_parameters(reward), **dict(params)}

    wanted = (task.reward, full(task.reward, task.reward_params), task.control_timestep, discount)
    return next((v for v in verdicts(analysis)
                 if (v.reward, full(v.reward, v.params), v.control_timestep, v.discount) == wanted),
                None)


def pilot_critic_finding(rows: list[PilotRow], analysis: dict | None) -> str:
    """Per pilot that has run: the critic's median mean estimate on its minibatches at the
    end, beside what hanging still is worth to an exact critic over the replay memory
    (`replay_value_of_constant_reward`, from the analysis's hanging-still return). Where
    they agree (HANGING_Q_TOLERANCE), the critic has learned the value of staying down: the
    agent is in that optimum, local where the analysis finds a better swing-up."""
    if analysis is None:
        return ""
    pairs, agreeing, worth_more = [], [], []
    for row in rows:
        if row.result is None or "metric_q_mean" not in row.result.metrics:
            continue
        task, agent = row.experiment.task, row.experiment.agent
        hanging = hanging_return(analysis, task)
        if hanging is None:
            continue
        worth = replay_value_of_constant_reward(hanging / task.episode_length, task.episode_length,
                                                agent.discount, agent.time_limit)
        estimate = float(critic_estimates(row.result)[1][-1])
        pairs.append(f"{row.experiment.name} {estimate:.1f} against {worth:.1f}")
        if abs(estimate - worth) <= HANGING_Q_TOLERANCE * max(abs(worth), 1.0):
            agreeing.append(row.experiment.name)
            verdict = verdict_for(analysis, task, agent.discount)
            if verdict is not None and verdict.asks_for_swing_up:
                worth_more.append(row.experiment.name)
    if not pairs:
        return ""
    text = ("At the end of the pilots, the critic's median mean estimate on its minibatches, "
            "beside what hanging still is worth there to an exact critic that samples every "
            "step of the replay memory alike: " + "; ".join(pairs) + ".")
    if agreeing:
        text += (f" Within {HANGING_Q_TOLERANCE:.0%} of each other on {', '.join(agreeing)}: "
                 "there the critic has learned the value of staying down, and the policy it "
                 "values is the one the agent follows. What fails is not the critic's estimate "
                 "but the search for a better policy")
        text += (f", since the analysis finds a swing-up worth more on {', '.join(worth_more)}."
                 if worth_more else ".")
    else:
        text += " On none do they agree: no pilot's critic is valuing hanging still."
    return text


def pilot_exploration_finding(rows: list[PilotRow], analysis: dict | None) -> str:
    """Per pilot that has run: the best return of any training episode (exploration noise
    on) beside what the analysis finds over the same episode, undiscounted, for the best
    swing-up and for hanging still, naming the pilots whose best episode did not come
    halfway from hanging still to that swing-up."""
    if analysis is None:
        return ""
    parts, short = [], []
    for row in rows:
        result = row.result
        if result is None or "train_returns" not in result.metrics:
            continue
        verdict = verdict_for(analysis, row.experiment.task, 1.0)
        if verdict is None:
            continue
        episodes = result.metrics["train_returns"]  # (trials, episodes)
        best = float(np.nanmax(episodes))
        parts.append(f"{row.experiment.name} {whole(best)} over {episodes.shape[0]} x "
                     f"{episodes.shape[1]:,} episodes (swing-up {whole(verdict.swing_up)}, "
                     f"hanging still {whole(verdict.hanging)})")
        if best < (verdict.swing_up + verdict.hanging) / 2:
            short.append(row.experiment.name)
    if not parts:
        return ""
    text = ("The best training episode, exploration noise on, of all of a pilot's trials, beside "
            "the analysis's best swing-up and hanging still over the same episode: "
            + "; ".join(parts) + ".")
    if short:
        text += (f" On {', '.join(short)}, no episode came halfway from hanging still to the "
                 "swing-up: in all that training, exploration produced no episode near the "
                 "swing-up's return, so the critic was never trained on anything like it.")
    return text


def pilot_choice(rows: list[PilotRow]) -> tuple[PilotRow | None, str]:
    """The task setting the evaluation should use, and why, by the stated rule: the first
    candidate (PILOTS, in order) on which Table 4.1 learns; failing all, the first
    deviation that learns. None, with what is missing, while that cannot be decided."""
    def complete(row):
        return row.result is not None and row.result.complete

    def name(row):
        return row.experiment.name

    def held(row):
        o = row.outcomes["balances"]
        return (f"{int(o.sum())} of {len(o)} trials"
                + ("" if complete(row) else f" run so far (of {row.result.trials_declared})")
                + " hold the pole at the end")

    def pending(row):
        return ("is damaged" if row.problem else "has not run yet" if row.result is None
                else "has not run enough trials to say")

    # In order: a setting that learns is chosen; one whose verdict is still open holds the
    # choice back, since it would win over every later setting if it learned.
    candidates = [r for r in rows if not r.deviation]
    for row in candidates:
        if row.learns:
            return row, f"Table 4.1 learns the swing-up on {name(row)}: {held(row)}."
        if row.verdict is None:
            return None, (f"No choice yet: Table 4.1 has learned on no candidate before "
                          f"{name(row)}, which {pending(row)}.")
    none = f"Table 4.1 learns on none of the {len(candidates)} candidates"
    for row in (r for r in rows if r.deviation):
        if row.learns:
            return row, (f"{none}; with {_differs_from_table_4_1(row.experiment)} (the "
                         f"bridge's finding) it learns on {name(row)} "
                         f"({row.experiment.title}): {held(row)}. "
                         "That is a deviation from the thesis, named as one.")
        if row.verdict is None:
            return None, (f"No choice yet: {none}, nor on any deviation before "
                          f"{name(row)}, which {pending(row)}.")
    return None, (f"{none}, nor on any deviation: "
                  + ", ".join(f"{name(r)} (not learned)"
                              for r in rows if r.deviation) + ".")


def _setting_pilot(registry: Registry, rows: list[PilotRow]) -> PilotRow | None:
    """The row of the recorded setting's pilot, when a setting is recorded and it has run."""
    if registry.setting is None:
        return None
    row = next((r for r in rows if r.experiment.name == registry.setting.pilot), None)
    return None if row is None or row.result is None else row


def budget_returns(registry: Registry, row: PilotRow) -> np.ndarray:
    """The setting pilot's test returns (trials, evaluations) that its budgets are read
    off: those of its first `Setting.budget_trials` trials where the setting names a
    number, else all stored. Trials added later still show in its curve; they do not move
    a budget."""
    returns = trial_returns(row.result)
    count = registry.setting.budget_trials
    if count is None:
        return returns
    rows = [i for i, trial in enumerate(row.result.trials) if trial < count]
    if len(rows) < count:
        raise ValueError(f"setting: budget_trials: the budgets are read off trials 0-{count - 1} "
                         f"of {row.experiment.name}, but its stored trials are "
                         f"{list(row.result.trials)}")
    return returns[rows]


def setting_budgets(registry: Registry, rows: list[PilotRow]) -> dict[str, int]:
    """The budget the rule of `ddpg.budgets` gives each experiment of the recorded setting
    that runs on the setting pilot's own reward: where that pilot's median curve has
    stopped moving (`budgets.MAX_BUDGET` while it still moves; at least the experiment's
    own warm-up plus `budgets.ROUND_TO`, as the rule says). An experiment with a reward of
    its own (the sparse ones) has no pilot curve of its reward, so it is not in the
    answer. Empty while no setting is recorded or its pilot has no result."""
    from ddpg import budgets

    row = _setting_pilot(registry, rows)
    if row is None:
        return {}
    out = {}
    for name in registry.setting.experiments:
        e = registry.resolve(name, "full")
        if e.task.reward != row.experiment.task.reward:
            continue
        curve = budgets.settling(row.result.eval_steps, budget_returns(registry, row),
                                 getattr(e.agent, "warmup_steps", 0))
        out[name] = budgets.MAX_BUDGET if curve.still_moving else curve.budget
    return out


def reference_budget_sentence(registry: Registry, name: str = "baseline") -> str:
    """The budget rule read off the reference's own full-profile trials, as a check on the
    budget it was given from the pilot's (fewer) trials: empty while none is stored or the
    stored one is damaged. It changes no budget: a result of another budget would be
    another config."""
    from ddpg import budgets

    try:
        stored = load_stored(name, "full", registry)
    except DamagedResult:
        return ""
    if stored is None:
        return ""
    e = stored.experiment
    curve = budgets.settling(stored.eval_steps, trial_returns(stored), e.agent.warmup_steps)
    trials = (f"{len(stored.trials)} trials" if stored.complete
              else f"the {len(stored.trials)} of {stored.trials_declared} trials stored")
    where = f"Read off {name}'s own full-profile curve ({trials}), the budget rule finds it"
    if curve.still_moving:
        capped = (", the most the rule gives,"
                  if e.run.total_steps >= budgets.MAX_BUDGET else "")
        return (f"{where} {curve.state()}: its {e.run.total_steps:,} steps{capped} may be "
                "too few, and its final returns may understate what the setting reaches.")
    than = ("the same as" if curve.budget == e.run.total_steps
            else "more than" if curve.budget > e.run.total_steps else "fewer than")
    return (f"{where} {curve.state()}, which gives {curve.budget:,} steps: {than} the "
            f"{e.run.total_steps:,} it ran.")


def setting_budget_sentence(registry: Registry, rows: list[PilotRow]) -> str:
    """What the budget rule gives the recorded setting's experiments, as a sentence."""
    from ddpg import budgets

    wanted = setting_budgets(registry, rows)
    if not wanted:
        return ""
    row = _setting_pilot(registry, rows)
    by_budget: dict[int, list[str]] = {}
    for name, budget in wanted.items():
        by_budget.setdefault(budget, []).append(name)
    parts = [f"{budget:,} steps for {', '.join(names)}" for budget, names in sorted(by_budget.items())]
    rest = [n for n in registry.setting.experiments if n not in wanted]
    curve = budgets.settling(row.result.eval_steps, budget_returns(registry, row),
                             row.experiment.agent.warmup_steps)
    count = registry.setting.budget_trials
    which = (f" (its first {count} trials, as experiments.yaml's setting names: those "
             "stored when the full production began)" if count is not None else "")
    moving = (f"The chosen pilot's curve{which} is {curve.sentence()}, so the rule caps the "
              f"setting at its most, {budgets.MAX_BUDGET:,} steps per trial, and a longer "
              "budget would have to be shown to pay. " if curve.still_moving else "")
    if moving:
        which = ""  # said once
    return (moving + f"Read off the chosen pilot's curve{which}, the budget rule gives "
            + "; ".join(parts)
            + (f"; {', '.join(rest)} run on a reward of their own and keep their declared budgets"
               if rest else "") + "." + _later_trials_sentence(registry, row))


def _later_trials_sentence(registry: Registry, row: PilotRow) -> str:
    """What the rule reads off all the setting pilot's stored trials, where more are stored
    than the budgets were read from: a check on those budgets, which it leaves as they are."""
    from ddpg import budgets

    count = registry.setting.budget_trials
    stored = len(row.result.trials)
    if count is None or stored <= count:
        return ""
    curve = budgets.settling(row.result.eval_steps, trial_returns(row.result),
                             row.experiment.agent.warmup_steps)
    gives = (f"the budget must exceed the pilot's {budgets.MAX_BUDGET:,}" if curve.still_moving
             else f"{curve.budget:,} steps")
    return (f" Read off all {stored} of its trials stored now, its curve is {curve.state()}: "
            f"{gives}, for the experiments on its reward with its warm-up. The budgets stay "
            "as read, since a budget moved after the production began would make every full "
            "result of the setting another config.")


def setting_check(registry: Registry, rows: list[PilotRow]) -> str:
    """Whether experiments.yaml's `setting` is the pilot rule's choice, as a sentence."""
    chosen = pilot_choice(rows)[0]
    chosen_name = None if chosen is None else chosen.experiment.name
    declared = registry.setting
    if declared is None:
        if chosen_name is None:
            return ("experiments.yaml records no setting yet, so the thesis's experiments run "
                    "on the tasks they declare.")
        return (f"The rule has chosen {chosen_name}, but experiments.yaml does not record it "
                "yet: the thesis's experiments still run on the tasks they declare.")
    if declared.pilot != chosen_name:
        return (f"experiments.yaml records {declared.pilot} as the setting, which is not the "
                f"rule's choice ({chosen_name or 'none yet'}): its "
                f"{len(declared.experiments)} experiments run on a setting the pilots do not "
                "support.")
    return (f"experiments.yaml records it as the setting of {len(declared.experiments)} "
            f"experiments ({', '.join(declared.experiments)}), giving as the reason: "
            f"{declared.reason}")


def evaluation_setting_sentence(registry: Registry) -> str:
    """What task the evaluation's experiments run on: experiments.yaml's setting, or the
    thesis's settings literally while none is recorded."""
    from tasks.config import TaskConfig

    declared = registry.setting
    if declared is None:
        return ("These experiments run the thesis's settings literally: its rewards on "
                f"dm_control's pole at the pole's own {TaskConfig().control_timestep:g} s step, "
                "since no task setting has been chosen yet.")
    declared_title = registry.declared[declared.pilot].get("title") or declared.pilot
    title = declared_title[0].lower() + declared_title[1:]
    return (f"These experiments run on the task setting the pilot curves chose, {title} "
            f"({declared.pilot}), wherever they do not set a field of their own; "
            f"experiments.yaml gives the reason: {declared.reason}")
