"""What the book's chapters share: which results they show, and how they plot them.

A chapter never trains: it asks `results(name)` for an experiment, which goes through
`ddpg.experiments.run_or_load`. The profile comes from one setting, $DDPG_BOOK_PROFILE
(default ``full``). With ``full`` an experiment whose full-profile result is not stored
falls back to the ``smoke`` profile (run here if need be, it takes about a minute) and
the figure says so: nothing in the book passes a smoke run for the thesis's experiment.
"""
from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np

from ddpg.experiments import ExperimentResult, load_registry, run_or_load

PROFILE_ENV = "DDPG_BOOK_PROFILE"
DEFAULT_PROFILE = "full"
FALLBACK_PROFILE = "smoke"

# Colours of the thesis's Figure 5.1: action blue, cart position green, angle red.
TRAJECTORY_COLOURS = ("tab:blue", "tab:green", "tab:red")
TRAJECTORY_LABELS = ("action a", "cart position $s_0$", "pole angle $s_1/\\pi$")


def book_profile() -> str:
    registry = load_registry()
    profile = os.environ.get(PROFILE_ENV, DEFAULT_PROFILE)
    if profile not in registry.profiles:
        raise ValueError(f"{PROFILE_ENV}: unknown profile {profile!r}; allowed: "
                         f"{', '.join(sorted(registry.profiles))}")
    return profile


class Shown(NamedTuple):
    """An experiment's result as a chapter shows it, and which profile it came from."""
    result: ExperimentResult
    profile: str
    wanted: str

    @property
    def fell_back(self) -> bool:
        return self.profile != self.wanted

    @property
    def note(self) -> str:
        """A sentence for the caption: where these numbers come from."""
        e = self.result.experiment
        trials, steps = len(e.run.seeds), e.run.total_steps
        text = f"Profile '{self.profile}': {trials} trials of {steps:,} steps"
        if self.fell_back:
            text += (f" (no '{self.wanted}' result is stored yet; "
                     f"python -m ddpg run {e.name} --profile {self.wanted} produces it)")
        return text + "."


def results(name: str, profile: str | None = None) -> Shown:
    from ddpg import store

    wanted = profile or book_profile()
    registry = load_registry()
    stored = store.load(registry.resolve(name, wanted))
    if stored is not None:
        return Shown(stored, wanted, wanted)
    used = FALLBACK_PROFILE if wanted == DEFAULT_PROFILE else wanted
    return Shown(run_or_load(name, used, registry, show_progress=False), used, wanted)


# --- measures of a result ---------------------------------------------------------------

def trial_returns(result: ExperimentResult) -> np.ndarray:
    """(trials, evaluations): each evaluation's test return, averaged over its episodes."""
    return result.test_returns.mean(axis=-1)


UPRIGHT = 0.1  # |s1 / pi| below this (18 degrees) counts as upright


def balances(trajectory: np.ndarray, tail: float = 0.25) -> bool:
    """Whether a test trajectory (steps, [a, s0, s1/pi]) keeps the pole upright over its
    last `tail` fraction."""
    last = trajectory[int(len(trajectory) * (1 - tail)):, 2]
    return bool(np.all(np.abs(last) < UPRIGHT))


def swings_up(trajectory: np.ndarray) -> bool:
    """Whether the pole is upright at some step of a test trajectory."""
    return bool(np.any(np.abs(trajectory[:, 2]) < UPRIGHT))


def final_outcomes(result: ExperimentResult) -> dict:
    """Per trial, at the last evaluation: return, swung up, balanced."""
    final = result.test_trajectories[:, -1]  # (trials, steps, 3), the first test episode
    return {"return": trial_returns(result)[:, -1],
            "swings_up": np.array([swings_up(t) for t in final]),
            "balances": np.array([balances(t) for t in final])}


# --- plots ----------------------------------------------------------------------------

def plot_returns(ax, shown: Shown, colour: str = "tab:blue", label: str | None = None):
    """Mean test return over trials (line) and interquartile range (band) against steps,
    the warm-up shaded: the layout of the thesis's Figures 5.2 to 5.9."""
    result = shown.result
    steps = result.eval_steps
    returns = trial_returns(result)
    q25, q75 = np.percentile(returns, [25, 75], axis=0)
    ax.fill_between(steps, q25, q75, color=colour, alpha=0.3, lw=0,
                    label=None if label else "interquartile range")
    ax.plot(steps, returns.mean(0), color="black" if label is None else colour,
            label=label or "mean")
    warmup = getattr(result.experiment.agent, "warmup_steps", 0)
    if warmup:
        ax.axvspan(0, min(warmup, steps[-1]), color="0.85", zorder=0,
                   label=None if label else "warm-up")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("test return")
    ax.set_xlim(0, steps[-1])


def returns_figure(shown: Shown, title: str):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    plot_returns(ax, shown)
    ax.set_title(title, fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return fig


def trajectories_figure(shown: Shown, trial: int = 0, points: int = 4):
    """Test trajectories of one trial at `points` evaluations spread over training: the
    action, the cart position and the normalised pole angle (the thesis's Figure 5.1)."""
    import matplotlib.pyplot as plt

    result = shown.result
    chosen = np.unique(np.linspace(0, len(result.eval_steps) - 1, points).round().astype(int))
    fig, axes = plt.subplots(1, len(chosen), figsize=(2.6 * len(chosen), 2.6), sharey=True)
    axes = np.atleast_1d(axes)
    for ax, index in zip(axes, chosen):
        trajectory = result.test_trajectories[trial, index]
        time = np.arange(len(trajectory)) * result.experiment.task.control_timestep
        for k in range(3):
            values = trajectory[:, k].astype(float)
            if k == 2:  # the angle wraps at +-1 (hanging): break the line there
                values[1:][np.abs(np.diff(values)) > 1.0] = np.nan
            ax.plot(time, values, color=TRAJECTORY_COLOURS[k], lw=1,
                    label=TRAJECTORY_LABELS[k])
        ax.set_title(f"after {result.eval_steps[index]:,} steps", fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylim(-1.05, 1.05)
    axes[0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


# --- algorithms beside their code ------------------------------------------------------

def source_of(fn) -> tuple[str, int, str]:
    """(path relative to the repository, first line, source text) of a function, closures
    included (the agent's functions are closures over its config)."""
    import inspect
    import textwrap
    from pathlib import Path

    from ddpg.experiments import REPO_ROOT

    lines, start = inspect.getsourcelines(fn)
    path = Path(inspect.getsourcefile(fn)).resolve().relative_to(REPO_ROOT)
    return str(path), start, textwrap.dedent("".join(lines))


def algorithm_html(title: str, steps: list[tuple[str, str, object, str]]) -> str:
    """An HTML table of an algorithm, one row per line (numbers, pseudo-code, the function
    that implements it, a remark), each function linked to its source printed below."""
    import html

    rows, sources, seen = [], [], {}
    for number, code, fn, remark in steps:
        path, start, text = source_of(fn)
        # make_ddpg.<locals>.update -> ddpg.ddpg_agent.make_ddpg.update
        name = f"{fn.__module__}.{fn.__qualname__.replace('<locals>.', '')}"
        anchor = f"src-{title.split()[1].strip('()').lower()}-{name.replace('.', '-')}"
        if anchor not in seen:
            seen[anchor] = True
            sources.append(f'<p id="{anchor}"><code>{html.escape(name)}</code> '
                           f'({html.escape(path)}, line {start})</p>'
                           f'<pre style="font-size:0.75em">{html.escape(text)}</pre>')
        rows.append(f"<tr><td>{number}</td><td>{code}</td>"
                    f'<td><a href="#{anchor}"><code>{html.escape(name)}</code></a>'
                    f"<br><small>{html.escape(path)}:{start}</small></td><td>{remark}</td></tr>")
    table = ("<table><thead><tr><th>line</th><th>step</th><th>implemented by</th>"
             "<th>remark</th></tr></thead><tbody>" + "".join(rows) + "</tbody></table>")
    return (f"<p><b>{html.escape(title)}</b></p>{table}"
            "<p><i>The functions, as this build imported them:</i></p>" + "".join(sources))


# --- the reproduction summary ----------------------------------------------------------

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


# Each claim: (the thesis's claim, the experiments it rests on, the rule as a sentence,
# the rule as a function of the shown results returning (holds, what was measured)).
def _claims():
    def baseline(s):
        b = _fraction(s["baseline"], "balances")
        return b >= 0.8, f"{b:.0%} of trials balance"

    def batch_norm(s):
        parts, ok = [], True
        for name in ("batch_norm_canonical", "batch_norm_ddpg_paper"):
            u, b = _fraction(s[name], "swings_up"), _fraction(s[name], "balances")
            ok &= u >= 0.5 and b <= 0.2
            parts.append(f"{name.removeprefix('batch_norm_')}: {u:.0%} swing up, {b:.0%} balance")
        return ok, "; ".join(parts)

    def worse(name):
        def rule(s):
            q25 = float(np.percentile(final_outcomes(s["baseline"].result)["return"], 25))
            m = _median(s[name])
            return m < q25, f"median {_n(m)} vs reference lower quartile {_n(q25)}"
        return rule

    def sparse_nothing(s):
        x = s["sparse_k1_warmup10k"]
        gain, b = _median(x) - _initial_median(x), _fraction(x, "balances")
        return gain < 10 * _sparse_magnitude(x) and b <= 0.2, \
            f"median gain {_n(gain)} over the initial policy, {b:.0%} balance"

    def k4_helps(s):
        one, four = s["sparse_k1_warmup10k"], s["sparse_k4_warmup10k"]
        a, b = _median(one) / _sparse_magnitude(one), _median(four) / _sparse_magnitude(four)
        return b > a, f"median return / k: {_n(b)} (k = 4) vs {_n(a)} (k = 1)"

    def warmup_helps(s):
        m = [_median(s[f"sparse_k4_warmup{w}"]) for w in ("10k", "50k")]
        return m[1] > m[0], f"median {_n(m[1])} (50k) vs {_n(m[0])} (10k)"

    def near_optimal(s):
        b = _fraction(s["sparse_k4_warmup100k"], "balances")
        return b >= 0.8, f"{b:.0%} of trials balance"

    return [
        ("The reference (handcrafted reward, no batch normalization) learns to swing up and "
         "balance, consistently", ["baseline"],
         "at least 80% of trials balance at the last evaluation", baseline),
        ("Batch normalization (either placement) swings up but fails to balance",
         ["batch_norm_canonical", "batch_norm_ddpg_paper"],
         "each placement: at least 50% of trials swing up, at most 20% balance", batch_norm),
        ("Without target networks the agent does worse", ["no_target_network", "baseline"],
         "median final return below the reference's lower quartile", worse("no_target_network")),
        ("Without experience replay the agent does worse", ["no_replay", "baseline"],
         "median final return below the reference's lower quartile", worse("no_replay")),
        ("A sparse reward with k = 1 and a 10k warm-up learns nothing", ["sparse_k1_warmup10k"],
         "median gain over the initial policy under 10 upright steps' reward, at most 20% "
         "balance", sparse_nothing),
        ("Raising the sparse reward to k = 4 helps", ["sparse_k1_warmup10k", "sparse_k4_warmup10k"],
         "median final return divided by k larger with k = 4", k4_helps),
        ("A longer warm-up (50k rather than 10k) helps", ["sparse_k4_warmup10k", "sparse_k4_warmup50k"],
         "median final return larger with the 50k warm-up", warmup_helps),
        ("With k = 4 and a 100k warm-up the policy is near optimal", ["sparse_k4_warmup100k"],
         "at least 80% of trials balance at the last evaluation", near_optimal),
    ]


def reproduction_rows(shown: dict[str, Shown]) -> list[dict]:
    """One row per claim of the thesis: the rule, what was measured, and the verdict.

    The verdict is ``reproduced`` or ``not reproduced`` only when every experiment the
    claim rests on comes from the full profile; otherwise ``not tested`` (a smoke run is
    shorter than the warm-up, so it can neither confirm nor refute a claim), with what
    the rule gives on the data shown."""
    rows = []
    for claim, names, rule, check in _claims():
        holds, measured = check(shown)
        profiles = sorted({shown[n].profile for n in names})
        full = profiles == [DEFAULT_PROFILE]
        verdict = ("reproduced" if holds else "not reproduced") if full else \
            f"not tested ({', '.join(profiles)} profile; the rule {'holds' if holds else 'fails'})"
        rows.append({"claim of the thesis": claim, "rule": rule, "measured": measured,
                     "profile": ", ".join(profiles), "verdict": verdict})
    return rows
