"""What the book shows of the task's own objective: for each reward, discount and control
step of the stored ``reward_objective`` analysis (`ddpg.experiments.loading.load_analysis`),
whether its optimum swings the pole up, and at which spin weight that turns."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from tasks import objective
from tasks.rewards import reward_parameters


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


def _asks(verdict: Verdict) -> str:
    return "asks for the swing-up" if verdict.asks_for_swing_up else "asks the pole to stay down"


def objective_finding(result: dict, discount: float = 0.99) -> str:
    """What the objective asks of the thesis's reward at the finest and the coarsest control
    step of the analysis, and the critical spin weight at the finest, as short sentences;
    the returns behind them are `thesis_reward_table`'s."""
    steps = result["analysis"].control_timesteps
    fine, coarse = min(steps), max(steps)
    at_fine, at_coarse = thesis_reward_verdict(result, fine, discount), \
        thesis_reward_verdict(result, coarse, discount)
    critical = critical_spin_weight(result, fine, discount)
    return (f"At dm_control's {fine:g} s step and a discount of {discount:g} per step, the "
            f"thesis's reward {_asks(at_fine)}. "
            + ("No swept spin weight makes the swing-up the optimum there. " if critical is None
               else f"Lowering the spin weight to {critical:g} makes the swing-up the optimum "
               "there. ")
            + f"At a {coarse:g} s step the thesis's own reward {_asks(at_coarse)}.")


def thesis_reward_table(result: dict, discount: float = 0.99):
    """The thesis's reward at each control step of the analysis: the best return found in
    each class, by how much the swing-up wins, what the objective asks for, and the largest
    swept spin weight at which the swing-up wins at that step."""
    import pandas as pd

    rows = []
    for step in result["analysis"].control_timesteps:
        v = thesis_reward_verdict(result, step, discount)
        critical = critical_spin_weight(result, step, discount)
        rows.append({"control step (s)": f"{step:g}", "best swing-up": f"{v.swing_up:.1f}",
                     "best staying down": f"{v.never_up:.1f}",
                     "swing-up minus staying down": f"{v.swing_up - v.never_up:+.1f}",
                     "the objective asks for": "swing-up" if v.asks_for_swing_up
                     else "staying down",
                     "largest spin weight at which the swing-up wins":
                     "none swept" if critical is None else f"{critical:g}"})
    return pd.DataFrame(rows).set_index("control step (s)")


def figure_table(result: dict, figures, control_timestep: float, discount: float = 0.99):
    """What the objective asks for on each of the thesis's figures at one control step and
    discount: `figures` is (figures, reward, params) per row, the figures' label typed by
    the chapter, the verdict read off the analysis."""
    import pandas as pd

    def asks(reward, params):
        for v in verdicts(result):
            if (v.reward, v.params, v.control_timestep, v.discount) == \
                    (reward, params, control_timestep, discount):
                return "swing-up" if v.asks_for_swing_up else "staying down"
        return "(not analysed)"

    rows = [{"thesis figures": label,
             "reward": objective.Setting(reward, params, discount).label.rsplit(", gamma", 1)[0],
             "the objective asks for": asks(reward, params)} for label, reward, params in figures]
    return pd.DataFrame(rows).set_index("thesis figures")


def verdict_table(result: dict):
    import pandas as pd

    rows = [{"control step (s)": f"{v.control_timestep:g}",
             "reward": v.label.rsplit(", gamma", 1)[0],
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
    thesis_weight = reward_parameters("handcrafted")["spin_cost"]
    for d, step in enumerate(spec.control_timesteps):
        for g, gamma in enumerate(spec.discounts):
            ax = axes[g, d]
            mine = sorted((v for v in vs if v.control_timestep == step and v.discount == gamma),
                          key=spin_weight)
            w = [spin_weight(v) for v in mine]
            ax.plot(w, [v.swing_up for v in mine], "o-", color="tab:green", label="best swing-up")
            ax.plot(w, [v.never_up for v in mine], "s--", color="tab:red",
                    label="best staying down")
            # The thesis's own weight, marked where each panel reads it.
            ax.axvline(thesis_weight, color="0.3", ls=":", lw=1,
                       label=f"the thesis's weight, {thesis_weight:g}")
            ax.set_title(f"{step:g} s per step, gamma {gamma:g}", fontsize=9)
            ax.set_xlabel("spin weight", fontsize=8)
            ax.set_ylabel("discounted return" if gamma < 1 else "return (undiscounted)",
                          fontsize=8)
            ax.tick_params(labelsize=7)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
    return fig


def trajectories_figure(result: dict, reward_index: int = 0, discount_index: int = 0):
    """The pole angle of the best sequence of each class, per control step."""
    import matplotlib.pyplot as plt

    spec = result["analysis"]
    steps = len(spec.control_timesteps)
    fig, axes = plt.subplots(1, steps, figsize=(3.6 * steps, 2.6), squeeze=False, sharey=True)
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
