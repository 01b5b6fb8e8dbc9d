"""The book's figures of results: learning curves in the layout of the thesis's Figures 5.2
to 5.9, and test trajectories as its Figure 5.1."""
from __future__ import annotations

import numpy as np

from ddpg.book.measures import band_steps_over_training, pinned_over_training, trial_returns
from ddpg.book.results import Shown
from ddpg.training.result import TRAJECTORY_FIELDS
from tasks.render import RAIL_HALF_LENGTH

# Colours of the thesis's Figure 5.1, per trajectory field: action blue, cart position
# green, angle red.
TRAJECTORY_STYLE = {"action": ("tab:blue", "action a"),
                    "cart_position": ("tab:green", "cart position $s_0$"),
                    "pole_angle_over_pi": ("tab:red", "pole angle $s_1/\\pi$")}


def steps_label(x, _position=None) -> str:
    """An axis's environment steps as "200k" or "1M", with no offset label."""
    if abs(x) >= 1e6:
        return f"{x / 1e6:g}M"
    return f"{x / 1e3:g}k" if abs(x) >= 1e3 else f"{x:g}"


def shade_warmup(ax, result, end: float, colour: str = "0.9", label: str | None = None) -> None:
    """The warm-up, in which the agent only fills its replay memory, as a grey strip."""
    warmup = getattr(result.experiment.agent, "warmup_steps", 0)
    if warmup:
        ax.axvspan(0, min(warmup, end), color=colour, zorder=0, label=label)


def steps_axis(ax) -> None:
    """Label the x axis in environment steps, as "200k"."""
    from matplotlib.ticker import FuncFormatter

    ax.xaxis.set_major_formatter(FuncFormatter(steps_label))
    ax.set_xlabel("environment steps")


def plot_returns(ax, shown: Shown, colour: str = "tab:blue", label: str | None = None,
                 line: tuple[float, str] | None = None, offset: float = 0.0):
    """Median test return over trials (line) and interquartile range (band) against steps,
    the warm-up shaded: the layout of the thesis's Figures 5.2 to 5.9, with the median the
    text quotes. `line` (value, label) draws a dotted reference, such as hanging still.
    `offset` is taken off every return: a shifted reward's shift over an episode, so that
    two rewards a constant apart are drawn on one scale."""
    result = shown.result
    steps = result.eval_steps
    returns = trial_returns(result) - offset
    q25, q50, q75 = np.percentile(returns, [25, 50, 75], axis=0)
    ax.fill_between(steps, q25, q75, color=colour, alpha=0.3, lw=0,
                    label=None if label else "interquartile range")
    ax.plot(steps, q50, color="black" if label is None else colour, label=label or "median")
    shade_warmup(ax, result, steps[-1], label=None if label else "warm-up")
    if line is not None:
        ax.axhline(line[0], color="0.3", ls=":", lw=1, label=line[1])
    steps_axis(ax)
    ax.set_ylabel("test return")
    ax.set_xlim(0, steps[-1])


def legend_below(fig, ax, columns: int = 4) -> None:
    """One legend for the figure, under its panels, so that it covers no data."""
    handles, labels = ax.get_legend_handles_labels()
    legend = fig.legend(handles, labels, loc="lower center", ncol=columns, fontsize=8,
                        frameon=False)
    # A trace drawn faint (the action, under the states) gets a full-strength legend line.
    for line in legend.get_lines():
        line.set_alpha(1.0)
        line.set_linewidth(max(line.get_linewidth(), 1.3))


def families_figure(title: str, pairs: list[tuple[str, Shown]], line=None, band: bool = False):
    """One thesis figure with both families' curves (label, Shown) in one panel: the
    thesis's agent and the one with the remedies, each as median and interquartile range.
    `band` adds a second panel, for a sparse reward: the steps of each test episode inside
    its upright band, what the reward pays k for and what the sparse rules compare."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2 if band else 1, figsize=(9.6 if band else 6.4, 3.6),
                             squeeze=False)
    ax = axes[0][0]
    colours = ("tab:blue", "tab:orange", "tab:green")
    for (label, shown), colour in zip(pairs, colours):
        plot_returns(ax, shown, colour=colour, label=label)
    if line is not None:
        ax.axhline(line[0], color="0.3", ls=":", lw=1, label=line[1])
    if band:
        ax.set_title("test return", fontsize=9)
        right = axes[0][1]
        for (label, shown), colour in zip(pairs, colours):
            plot_band_steps(right, shown, colour)
        right.set_xlim(ax.get_xlim())
        fig.suptitle(title, fontsize=10)
    else:
        ax.set_title(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    legend_below(fig, ax, columns=3)
    return fig


def plot_band_steps(ax, shown: Shown, colour: str) -> None:
    """Median and interquartile range over trials of the steps in the sparse reward's
    upright band, in the test episode of each kept evaluation (`band_steps_over_training`)."""
    result = shown.result
    steps = np.asarray(result.trajectory_steps)
    q25, q50, q75 = np.percentile(band_steps_over_training(result), [25, 50, 75], axis=0)
    ax.fill_between(steps, q25, q75, color=colour, alpha=0.3, lw=0)
    ax.plot(steps, q50, color=colour, marker=".", ms=3)
    shade_warmup(ax, result, steps[-1])
    steps_axis(ax)
    ax.set_ylabel("steps in the upright band")
    ax.set_title("steps in the band, per test episode", fontsize=9)


def comparison_figure(panels: list[tuple[str, list[tuple[str, Shown]]]], mark: float | None = None):
    """One panel per (title, [(label, Shown)]), side by side on one return scale, each run
    as median and interquartile range in the same colour in every panel (the first, the
    reference, in near-black). `mark` draws a dashed vertical line at that step, in every panel."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(max(6.4, 4.2 * len(panels)), 3.8),
                             sharey=True, squeeze=False)
    colours = {}
    palette = iter(("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"))
    for ax, (title, named) in zip(axes[0], panels):
        for label, shown in named:
            # The reference in near-black: the warm-up strip behind it is light grey.
            colour = colours.setdefault(label, "0.15" if not colours else next(palette))
            plot_returns(ax, shown, colour=colour, label=label)
        # Each run sets the axis to its own length; the panel spans the longest.
        ax.set_xlim(0, max(shown.result.eval_steps[-1] for _, shown in named))
        if mark is not None:
            ax.axvline(mark, color="0.3", ls="--", lw=1)
        ax.set_title(title, fontsize=10)
    for ax in axes[0][1:]:
        ax.set_ylabel("")
    handles = {}
    for ax in axes[0]:
        for h, l in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(l, h)
    # Long labels (the runs' titles) stack in two columns rather than run off the figure.
    columns = 2 if max(map(len, handles)) > 30 else min(4, len(handles))
    rows = -(-len(handles) // columns)
    fig.tight_layout(rect=(0, 0.03 + 0.05 * rows, 1, 1))
    fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=columns,
               fontsize=8, frameon=False)
    return fig


def pinned_figure(named: list[tuple[str, Shown]]):
    """The share of trials whose test episode is pinned (`measures.pinned`) at each kept
    evaluation, one line per (label, result): when each setting's actors saturate, and
    whether they come back. A share, not a count, so that a partial result reads alike."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import PercentFormatter

    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    for k, (label, shown) in enumerate(named):
        result = shown.result
        share = pinned_over_training(result).mean(axis=0)
        # Each line is drawn thinner than the one before, so that lines which coincide (two
        # settings that never saturate) both stay visible.
        widen = len(named) - 1 - k
        ax.plot(result.trajectory_steps, share, marker="o", lw=1.2 + 0.7 * widen,
                ms=2.5 + widen, label=f"{label} ({len(result.trials)} trials)")
    steps_axis(ax)
    ax.set_ylabel("trials pinned at full force")
    ax.yaxis.set_major_formatter(PercentFormatter(1.0))
    ax.set_ylim(-0.03, 1.03)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def returns_figure(shown: Shown, title: str, line=None):
    """One experiment's test return, median and interquartile range, the legend below."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    plot_returns(ax, shown, line=line)
    ax.set_title(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    legend_below(fig, ax)
    return fig


def _plot_trajectory(ax, trajectory: np.ndarray, control_timestep: float):
    time = np.arange(len(trajectory)) * control_timestep
    for k, field in enumerate(TRAJECTORY_FIELDS):
        values = trajectory[:, k].astype(float)
        if field == "pole_angle_over_pi":  # wraps at +-1 (hanging): break the line there
            values[1:][np.abs(np.diff(values)) > 1.0] = np.nan
        colour, label = TRAJECTORY_STYLE[field]
        # The action may switch from rail to rail at every step: drawn thin, faint and under
        # the states, it no longer hides them.
        style = dict(lw=0.4, alpha=0.3, zorder=1) if field == "action" else dict(lw=1.3, zorder=2)
        ax.plot(time, values, color=colour, label=label, **style)
    ax.set_xlabel("time (s)")
    # The action and the angle over pi lie in [-1, 1]; the cart runs on the whole rail, so
    # the axis spans the rail (panels share it).
    ax.set_ylim(-RAIL_HALF_LENGTH - 0.05, RAIL_HALF_LENGTH + 0.05)


def final_episodes_figure(result, columns: int = 4):
    """The last test episode of every stored trial, side by side in rows of `columns`: how
    each trial ends (holding the pole, spinning it, or leaving it down)."""
    import matplotlib.pyplot as plt

    n = len(result.trials)
    rows, cols = -(-n // columns), min(n, columns)
    fig, axes = plt.subplots(rows, cols, figsize=(2.4 * cols, 2.5 * rows), sharey=True,
                             squeeze=False)
    for ax, trial, trajectory in zip(axes.flat, result.trials, result.test_trajectories[:, -1]):
        _plot_trajectory(ax, trajectory, result.experiment.task.control_timestep)
        ax.set_title(f"trial {trial}", fontsize=9)
    for ax in list(axes.flat)[n:]:
        ax.set_axis_off()
    for ax in axes[:, 0]:
        ax.set_ylabel("state and action")
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    legend_below(fig, axes[0, 0], columns=3)
    return fig


def trajectories_figure(shown: Shown, trial: int | None = None, points: int = 4):
    """Test trajectories of one stored trial (its number; the first stored by default) at `points`
    evaluations spread over training, among those whose trajectories are kept: the action,
    the cart position and the normalised pole angle (the thesis's Figure 5.1)."""
    import matplotlib.pyplot as plt

    result = shown.result
    trial = result.trials[0] if trial is None else trial
    steps = result.trajectory_steps
    chosen = np.unique(np.linspace(0, len(steps) - 1, points).round().astype(int))
    # Two panels a row: four in one row left each too small to read at the page's width.
    cols = min(2, len(chosen))
    rows = -(-len(chosen) // cols)
    fig, grid = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.5 * rows), sharey=True,
                             squeeze=False)
    axes = grid.ravel()
    for ax, index in zip(axes, chosen):
        trajectory = result.test_trajectories[result.trials.index(trial), index]
        _plot_trajectory(ax, trajectory, result.experiment.task.control_timestep)
        ax.set_title(f"after {steps_label(int(steps[index]))} steps", fontsize=9)
    for ax in axes[len(chosen):]:
        ax.set_axis_off()
    for ax in grid[:, 0]:
        ax.set_ylabel("state and action")
    # The legend below the panels: inside one, the action's trace hid the states'.
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    legend_below(fig, axes[0], columns=3)
    return fig


def paired_trials_figure(named: list[tuple[str, Shown]], trials, rest: float | None = None):
    """One panel per result (title, Shown), each with a line per named trial: the same
    trial (seed) in the same colour in every panel, so that a run can be followed from one
    agent to the other (a panel whose result lacks a trial leaves it out); the warm-up
    shaded and, where given, the return of an actor at rest dotted."""
    import matplotlib.pyplot as plt

    # Each panel on its own scale: a run stuck near 0 beside one that reaches thousands
    # would read as a flat line on a shared axis.
    fig, axes = plt.subplots(1, len(named), figsize=(5 * len(named), 3.4), squeeze=False)
    colours = plt.get_cmap("tab10")
    for ax, (title, shown) in zip(axes[0], named):
        result = shown.result
        returns = trial_returns(result)
        for i, trial in enumerate(trials):
            if trial not in result.trials:  # a result not yet holding every trial
                continue
            ax.plot(result.eval_steps, returns[result.trials.index(trial)],
                    color=colours(i % 10), lw=1, label=f"trial {trial}")
        shade_warmup(ax, result, result.eval_steps[-1], colour="0.85")
        if rest is not None:
            ax.axhline(rest, color="black", ls=":", lw=1)
        ax.set_title(title, fontsize=9)
        steps_axis(ax)
        ax.set_xlim(0, result.eval_steps[-1])
    for ax in axes[0]:
        ax.set_ylabel("test return")
    fig.tight_layout(rect=(0, 0.14, 1, 1))
    legend_below(fig, axes[0, -1], columns=5)
    return fig
