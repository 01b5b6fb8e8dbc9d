"""What the stored ``exploration_reach`` analysis shows (`ddpg.experiments.analyses`): how
often each exploration brings the pole into the sparse reward's band from the hanging
start, and how many rewarded transitions each sparse run's replay memory holds when its
warm-up ends. The second is read off the replayed warm-up, which is checked against each
run's own stored train returns (`warmup_check`).
"""
from __future__ import annotations

import numpy as np

from ddpg.book.plots import legend_below
from ddpg.book.tables import agree, counted, whole
from ddpg.experiments.analyses import OWN_EXPLORATION
from ddpg.experiments.store import ExperimentResult

# How the book names each exploration of the analysis.
LABELS = {OWN_EXPLORATION: "the author's noise (dt = 1, the warm-up's)",
          "sb3_noise": "the noise stepped as stable-baselines3 does (dt = 0.01)",
          "uniform": "uniform random actions"}


def _label(name: str) -> str:
    return LABELS.get(name, name)


def band_threshold(found: dict) -> float:
    """The sparse reward's band edge |s1| < threshold, as the analysed run declared it."""
    return float(dict(found["analysis"].experiment.task.reward_params)["threshold"])


def _judged(found: dict, name: str, measure: str) -> np.ndarray:
    """(trials, episodes): `measure` of exploration `name` over the episodes every
    exploration is judged on, the analysis's `episodes` per trial (for the experiment's
    own, the first of its warm-up)."""
    return found[f"{name}_{measure}"][:, :found["analysis"].episodes]


def reach_setup(found: dict) -> str:
    """What the analysis replays and beside which explorations, from its declaration."""
    declared = found["analysis"]
    run = declared.experiment.title
    text = (f"The first {counted(declared.episodes, 'episode')} of each of the "
            f"{len(declared.trials)} trials' warm-ups ({run[0].lower() + run[1:]}) are replayed "
            "from their seeds, without learning.")
    others = [_label(str(n)) for n in found["explorations"] if str(n) != OWN_EXPLORATION]
    if others:
        listed = ", ".join(others[:-1]) + " and " + others[-1] if len(others) > 1 else others[0]
        text += (f" Beside them run {counted(len(others), 'other exploration')}: {listed}.")
    if "uniform" in [str(n) for n in found["explorations"]]:
        text += " Uniform random actions are the warm-up of TD3's and Spinning Up's code."
    return text


def reach_rows(found: dict) -> list[dict]:
    """One row per exploration: its episodes, how many entered the band and their share, the steps
    in the band per episode (median and mean) and the pole's closest approach to upright
    (the median over episodes of each episode's least |s1| and best cos s1)."""
    rows = []
    for name in found["explorations"]:
        band, least, best = (_judged(found, name, m)
                             for m in ("band_steps", "least_angle", "best_cos"))
        rows.append({"exploration": _label(str(name)), "episodes": int(band.size),
                     "entered the band (episodes)": int((band > 0).sum()),
                     "entered the band": float((band > 0).mean()),
                     "steps in the band (median)": float(np.median(band)),
                     "steps in the band (mean)": float(band.mean()),
                     "least |s1| (median, rad)": float(np.median(least)),
                     "best cos s1 (median)": float(np.median(best))})
    return rows


def reach_table(found: dict):
    import pandas as pd

    # The exploration as the first column, not a named index: that would add a header row
    # of empty cells (as `tables.one_header_row` avoids for plain tables).
    frame = pd.DataFrame(reach_rows(found))
    return frame.style.hide(axis="index").format({"entered the band": "{:.0%}", "steps in the band (median)": "{:.0f}",
                               "steps in the band (mean)": "{:.2f}",
                               "least |s1| (median, rad)": "{:.3f}",
                               "best cos s1 (median)": "{:.4f}"})


def warmup_check(found: dict, result: ExperimentResult) -> dict:
    """For a sparse run: the rewarded transitions in each trial's replay memory at the end
    of its warm-up (``counts``, per trial), and how the replayed warm-up compares with the
    run's own stored train returns of those episodes, at the run's reward magnitude k.

    The pole's states are the run's (a state that differed at all would soon differ
    widely: the pole is chaotic), but a program compiled for another run (another warm-up
    length, another layout of seeds) may round the reward's test |s1| < threshold the
    other way at a state on the band's very edge. Such a step moves an episode's return
    by exactly k. ``agree`` marks the trials whose every episode agrees to 1e-3;
    ``edge_steps`` counts the steps that differ by k; ``same_run`` is false where any
    episode differs otherwise (not this run's warm-up). Raises ValueError where the
    analysis does not cover the run's warm-up."""
    analysis = found["analysis"]
    experiment = result.experiment
    length = experiment.task.episode_length
    episodes = experiment.agent.warmup_steps // length
    if (experiment.agent.warmup_steps > analysis.warmup_steps
            or length != analysis.experiment.task.episode_length):
        raise ValueError(f"{experiment.name}: its warm-up of {experiment.agent.warmup_steps} "
                         f"steps is not inside the analysis's ({analysis.warmup_steps})")
    trials = [t for t in result.trials if t in analysis.trials]
    where = [list(analysis.trials).index(t) for t in trials]
    band = found[f"{OWN_EXPLORATION}_band_steps"][where, :episodes]
    k_analysis = float(dict(analysis.experiment.task.reward_params)["magnitude"])
    k_run = float(dict(experiment.task.reward_params)["magnitude"])
    replayed = found[f"{OWN_EXPLORATION}_returns"][where, :episodes] - (k_analysis - k_run) * band
    stored = result.metrics["train_returns"][[list(result.trials).index(t) for t in trials],
                                             :episodes]
    gap = stored - replayed
    steps = np.round(gap / k_run)
    on_edge = np.abs(gap - k_run * steps) < 1e-3
    return {"counts": band.sum(axis=1), "agree": np.all(np.abs(gap) < 1e-3, axis=1),
            "edge_steps": int(np.abs(steps[on_edge]).sum()), "same_run": bool(on_edge.all())}


def replay_rows(found: dict, results: dict[str, ExperimentResult]) -> list[dict]:
    """Per sparse run (name -> stored result): its warm-up and k, the rewarded transitions
    in its replay memory when the warm-up ends (median and range over its trials), and
    how many trials' replayed returns agree with its own (`warmup_check`). No count is
    given for a run whose returns are not those of the replayed warm-up."""
    rows = []
    for name, result in results.items():
        check = warmup_check(found, result)
        counts, agreeing, same = check["counts"], check["agree"], check["same_run"]
        agreement = f"{int(agreeing.sum())} of {len(agreeing)}"
        if check["edge_steps"]:
            edge = check["edge_steps"]
            agreement += f"; {counted(edge, 'step')} on the band's edge {agree(edge, 'differs', 'differ')}"
        rows.append({"run": name, "warm-up": f"{result.experiment.agent.warmup_steps // 1000}k",
                     "k": whole(dict(result.experiment.task.reward_params)["magnitude"]),
                     "trials": len(counts),
                     "rewarded transitions (median)": whole(np.median(counts)) if same else "-",
                     "(range)": f"{whole(counts.min())}-{whole(counts.max())}" if same else "-",
                     "trials whose returns agree": agreement if same else "none: another run"})
    return rows


REPLAY_COLUMNS = ("run", "warm-up", "k", "trials", "rewarded transitions (median)", "(range)",
                  "trials whose returns agree")


def replay_table(found: dict, results: dict[str, ExperimentResult]):
    """`replay_rows` as a table, indexed by run (empty where no full-profile run is shown)."""
    import pandas as pd

    return pd.DataFrame(replay_rows(found, results), columns=list(REPLAY_COLUMNS)).set_index("run")


def reach_figure(found: dict):
    """The share of episodes whose pole came within x of upright, for each exploration
    (x on a log scale), with the band's edge marked: where a curve crosses it is the
    share of episodes that were rewarded at least once."""
    import matplotlib.pyplot as plt

    threshold = band_threshold(found)
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    for name in found["explorations"]:
        least = np.sort(_judged(found, name, "least_angle").ravel())
        share = np.arange(1, least.size + 1) / least.size
        ax.step(np.maximum(least, 1e-5), share, where="post", label=_label(str(name)))
    ax.axvline(threshold, color="black", linestyle=":", linewidth=1)
    ax.annotate(f"the band, |s1| < {threshold:g}", (threshold, 0.95), xytext=(4, 0),
                textcoords="offset points", fontsize=8, va="top")
    ax.set_xscale("log")
    ax.set_xlim(1e-4, np.pi)
    ax.set_ylim(0, 1)
    ax.set_xlabel("closest approach to upright in the episode, least |s1| (rad)")
    ax.set_ylabel("share of episodes")
    # Under the panel: inside it, the band's dotted edge ran through the legend's text.
    fig.tight_layout(rect=(0, 0.16, 1, 1))
    legend_below(fig, ax, columns=2)
    return fig


def reach_sentence(found: dict) -> str:
    """The thesis's premise, measured: how often the warm-up's own exploration is
    rewarded, against the others."""
    rows = {r["exploration"]: r for r in reach_rows(found)}
    own = rows[_label(OWN_EXPLORATION)]
    share = own["entered the band"]
    if share == 0:
        return (f"No episode of {own['exploration']} entered the band in {own['episodes']}: "
                "the warm-up alone gives the critic no reward to learn from.")
    others = [r for name, r in rows.items() if name != own["exploration"]]
    best = max(others, key=lambda r: r["entered the band"]) if others else None
    # Opening on "Of": a sentence that opens on a numeral reads as the end of the last.
    text = (f"Of the {own['episodes']} episodes of {own['exploration']}, "
            f"{own['entered the band (episodes)']} "
            f"({share:.0%}) entered the band at least once.")
    if best is not None:
        text += f" With {best['exploration']}, {best['entered the band']:.0%} did."
    return text
