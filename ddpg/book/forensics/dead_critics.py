"""What a stored critic_ranking analysis (`ddpg.experiments.analyses.CriticRanking`) shows, per trial: whether
its actor is pinned on the fresh episode, how many units of each hidden layer of its critic
are still alive there, how often the critic is flat in the action (one Q whatever the
action), how much it prefers the actor's action to rest, and how often it ranks the
actor's rail highest; with the book's table and sentence.
"""
from __future__ import annotations

import dataclasses
import types

import numpy as np

from ddpg.book import measures
from ddpg.book.tables import agree, counted
from ddpg.experiments.manifest import processor_model
from tasks.rewards import reward_parameters


@dataclasses.dataclass(frozen=True)
class Ranking:
    """One trial's critic over the states of its actor's episode."""

    trial: int
    pinned: bool            # the episode at full force one way (`measures.pinned`'s rule)
    alive: tuple[int, ...]  # per hidden layer, units alive at some state and grid action
    flat: float             # share of steps whose Q is the same at every grid action
    preference: float       # median over steps of Q(s, pi(s)) - Q(s, 0)
    rail_best: float        # share of steps whose best grid action is the actor's own rail
    exact_rail: float       # share of steps whose action is exactly +-1: tanh there passes
                            # no gradient at all (its derivative, 1 - tanh^2, is 0 in float32)


def rankings(stored: dict) -> list[Ranking]:
    """Per trial, from a stored critic_ranking result: its actor pinned or not, its
    critic's live units, how often the critic is flat in the action, how much it prefers
    the actor's action to rest, and how often it ranks the actor's rail highest (a flat
    critic ranks no action above another, so its steps count as not)."""
    grid = stored["grid"]
    rest = int(np.argmin(np.abs(grid)))
    out = []
    for i, trial in enumerate(stored["trials"]):
        action, q_actor, q_grid = stored["action"][i], stored["q_actor"][i], stored["q_grid"][i]
        side = 1.0 if np.mean(action >= 0) >= 0.5 else -1.0  # the commoner direction
        rail = int(np.argmin(np.abs(grid - side)))
        flat = np.ptp(q_grid, axis=1) == 0.0
        best = np.where(flat, -1, np.argmax(q_grid, axis=1))
        out.append(Ranking(
            trial=int(trial),
            pinned=bool(measures.one_way_share(action) >= measures.PINNED),
            alive=tuple(int(a) for a in stored["alive"][i]),
            flat=float(flat.mean()),
            preference=float(np.median(q_actor - q_grid[:, rest])),
            rail_best=float(np.mean(best == rail)),
            exact_rail=float(np.mean(np.abs(action) == 1.0))))
    return out


def table_rows(found: list[Ranking], sizes) -> list[dict[str, str]]:
    """One row per trial, for the book's table."""
    return [{"trial": str(r.trial), "pinned": "yes" if r.pinned else "no",
             "live units per hidden layer": " / ".join(
                 f"{a} of {n}" for a, n in zip(r.alive, sizes)),
             "steps with Q flat in a": f"{r.flat:.0%}",
             "median Q(s, pi(s)) - Q(s, 0)": f"{r.preference:+.4f}",
             "steps with the actor's rail best": f"{r.rail_best:.0%}",
             "steps with a exactly at a rail": f"{r.exact_rail:.0%}"} for r in found]


def sparse_action_cost(task) -> float:
    """The sparse reward's c in -c a^2, as `task` (a tasks.TaskConfig) sets it."""
    if task.reward != "sparse":
        raise ValueError(f"task.reward: the action cost is the sparse reward's, got "
                         f"{task.reward!r}; allowed: 'sparse'")
    return float({**reward_parameters("sparse"), **task.reward_params}["action_cost"])


def dead_sentence(found: list[Ranking], sizes, action_layer: int,
                  cost: float | None = None) -> str:
    """How many critics have no live unit left in a hidden layer at or after the one the
    action enters (so Q cannot depend on the action there), of the pinned trials and of
    the others, and what that means for the actor's gradient; as a sentence. With the
    sparse reward's action `cost`, also that it cannot reach such an actor."""
    if not found:
        raise ValueError("found: no trial to describe")

    def dead(r: Ranking) -> bool:
        return any(a == 0 for a in r.alive[action_layer:])

    groups = [(pinned, [r for r in found if r.pinned == pinned]) for pinned in (True, False)]
    groups = [(pinned, group) for pinned, group in groups if group]
    living = [r for r in found if not dead(r)]
    median_alive = np.median([r.alive[action_layer] for r in living]) if living else 0
    dead_count = sum(dead(r) for r in found)
    # A sentence never opens on a numeral: it reads as the end of the one before.
    where = (f"where the action enters ({', '.join(str(n) for n in sizes[action_layer:])} "
             "units), on a fresh episode of its actor")
    critics = counted(len(found), "critic")
    if dead_count:
        text = (f"Of the {critics}, {dead_count} {agree(dead_count, 'has', 'have')} no live "
                f"unit left {where}.")
        if len(groups) == 2:
            (_, held), (_, free) = groups
            text += (f" That is {sum(map(dead, held))} of the {len(held)} whose actor is "
                     f"pinned on it, and {sum(map(dead, free))} of the {len(free)} whose actor "
                     "is not.")
        else:
            text += f" {'Every' if groups[0][0] else 'No'} actor of theirs is pinned on it."
    else:
        text = f"None of the {critics} has lost every unit {where}."
    if living:
        units = f"{counted(round(median_alive), 'live unit')} in that layer"
        if len(living) == 1:
            keep = "It keeps" if dead_count == 0 else "The other one keeps"
        else:
            keep = ("They keep" if dead_count == 0 else f"The other {len(living)} keep") + \
                " a median of"
        text += f" {keep} {units}."
    if dead_count:
        text += (" Such a critic returns one number whatever the action. Its gradient in the "
                 "action, all that the actor's update follows, is then exactly zero on the "
                 "states its actor now visits. The transitions it collects cannot move it" + (
                     "." if cost is None else
                     f", and the action cost of {cost:g} cannot reach it through them."))
    held = [r for r in living if r.pinned]
    if cost is not None and held:
        # One critic gets its own numbers, several their median: never "a median" of one.
        one = len(held) == 1
        median = "" if one else "a median of "
        text += (f" The {'critic of the pinned actor' if one else 'critics of pinned actors'} "
                 f"that still {agree(len(held), 'depends', 'depend')} on the action "
                 f"{agree(len(held), 'values its', 'value their')} actor's action above rest "
                 f"by {median}{np.median([r.preference for r in held]):+.3f}. The true "
                 f"difference, for an actor at full force that never reaches the band, is "
                 f"-{cost:g}. {'It ranks' if one else 'They rank'} the actor's rail best of the "
                 f"grid on {median}{np.median([r.rail_best for r in held]):.0%} of the steps.")
    return text


def _as_result(stored: dict):
    """A stored analysis's reruns as `measures` reads a result (test returns, evaluation
    steps, and the run's budget: the analysis's steps)."""
    return types.SimpleNamespace(test_returns=stored["test_returns"],
                                 eval_steps=stored["eval_steps"],
                                 experiment=stored["analysis"].experiment)


def remedy_sentence(before: dict, after: dict, change: str) -> str:
    """How the same trials fared, at the same step, with `change` (the stored analysis
    `after`, whose overrides make it) and without it (`before`): pinned actors on the
    fresh episode, the critics' active units where the action enters and their flat steps,
    the last evaluation's median test return, and the trials whose test episodes stopped
    changing over the later half of the run; then what holds the actors still pinned."""
    runs = [(s["analysis"].trials, s["analysis"].steps) for s in (before, after)]
    if runs[0] != runs[1]:
        raise ValueError(f"after: the same trials and steps as before, got {runs[1]} "
                         f"against {runs[0]}")
    layer = after["analysis"].experiment.agent.critic_action_layer
    size = after["analysis"].experiment.agent.critic_hidden[layer]

    def facts(stored):
        found = rankings(stored)
        still = measures.unchanged_over_later_half(_as_result(stored))
        return {"pinned": sum(r.pinned for r in found),
                "active": float(np.median([r.alive[layer] for r in found])),
                "flat": float(np.median([r.flat for r in found])),
                "return": float(np.median(stored["test_returns"][:, -1].mean(axis=-1))),
                "still": int(still.sum()), "found": found}

    b, a = facts(before), facts(after)
    n = len(a["found"])
    text = (f"With {change}, the same {n} trials at the same step (without it in brackets): "
            f"{a['pinned']} of them end pinned on the fresh episode ({b['pinned']}); a median "
            f"of {a['active']:.0f} of the {size} units where the action enters have a "
            f"positive output at some state and action ({b['active']:.0f}); the critics are "
            f"flat in the action on a median of {a['flat']:.0%} of the steps "
            f"({b['flat']:.0%}); the last evaluation's median test return is "
            f"{a['return']:.1f} ({b['return']:.1f}); and {a['still']} of the {n} trials' "
            f"test episodes were the same to the bit over the later half of the run "
            f"({b['still']}).")
    held = [r for r in a["found"] if r.pinned]
    if not held:
        return text + " No actor ends pinned." + _goal_clause(after, n)

    def critics(count, verb):
        return f"{count} has a critic that {verb}s" if count == 1 else f"{count} have critics that {verb}"

    follow = sum(r.rail_best >= 0.5 for r in held)
    against = [r for r in held if r.preference < 0]
    text += (f" Of the {len(held)} still pinned, {critics(follow, 'rank')} the actor's rail "
             f"best of the grid on most steps of the episode")
    if against:
        text += (f", and {critics(len(against), 'value')} rest above the actor's action (a "
                 f"median of {np.median([r.preference for r in against]):+.4f}), a slope that "
                 f"points off the rail")
    exact = float(np.median([r.exact_rail for r in held]))
    text += (f"; their actions are exactly at the rail, where tanh passes no gradient at "
             f"all, on a median of {exact:.0%} of the steps.")
    if exact >= measures.PINNED and all(r.flat == 0.0 for r in held):
        text += (" A critic that cannot go flat does not free them, then: the actor's own "
                 "tanh, saturated, holds it at the rail whatever its critic's slope.")
    return text


def remedy_rows(analyses: dict[str, dict]) -> list[dict[str, str]]:
    """One row per stored analysis of the same trials and steps (the remedies tried, and
    none): the critic's non-linearity and the actor's saturation cost it ran with, then
    over its trials the pinned actors, the medians of the steps with the critic flat in
    the action and with the action exactly at a rail, the median last test return, and the
    trials whose return is above 0 (on the sparse reward, an actor at rest's) at the last
    evaluation and at any."""
    _check_same_runs(analyses)
    rows = []
    for name, stored in analyses.items():
        agent = stored["analysis"].experiment.agent
        found = rankings(stored)
        means = stored["test_returns"].mean(axis=-1)
        last = means[:, -1]
        rows.append({"analysis": name, "critic": agent.critic_activation,
                     "actor's saturation cost": f"{agent.actor_saturation_penalty:g}",
                     "pinned": f"{sum(r.pinned for r in found)} of {len(found)}",
                     "steps with Q flat in a (median)": f"{np.median([r.flat for r in found]):.0%}",
                     "steps with a exactly at a rail (median)":
                         f"{np.median([r.exact_rail for r in found]):.0%}",
                     "last test return (median)": f"{np.median(last):.1f}",
                     "trials above 0": f"{int((last > 0).sum())} of {len(found)}",
                     "trials above 0 at some evaluation":
                         f"{int((means > 0).any(axis=1).sum())} of {len(found)}"})
    return rows


def _check_same_runs(analyses: dict[str, dict]) -> None:
    runs = {(tuple(int(t) for t in s["analysis"].trials), s["analysis"].steps)
            for s in analyses.values()}
    if len(runs) != 1:
        raise ValueError(f"analyses: the same trials and steps in every one, got "
                         f"{sorted(runs)}")


def _above_zero(stored: dict) -> tuple[int, int]:
    """Trials whose mean test return is above an actor at rest's at the last evaluation,
    and at any."""
    above = stored["test_returns"].mean(axis=-1) > measures.SPARSE_REST_RETURN
    return int(above[:, -1].sum()), int(above.any(axis=1).sum())


def _cell_facts(stored: dict) -> dict:
    found = rankings(stored)
    above, ever = _above_zero(stored)
    return {"pinned": sum(r.pinned for r in found),
            "flat": float(np.median([r.flat for r in found])),
            "still": int(measures.unchanged_over_later_half(_as_result(stored)).sum()),
            "above": above, "ever": ever, "n": len(found)}


def two_by_two_sentence(none: dict, leaky: dict, wall: dict, both: dict) -> str:
    """The four reruns of the same trials (the thesis's critic, a leaky critic, the
    saturation cost, both), in words: per cell the pinned actors, the critics' median flat
    steps, the trials frozen over the later half and those above 0 (rest, on the sparse
    reward) are `remedy_rows`' table; this says which change removed which lock, each only
    where the counts show it with either value of the other change."""
    _check_same_runs({"none": none, "leaky": leaky, "wall": wall, "both": both})
    f = {name: _cell_facts(s) for name, s in
         (("none", none), ("leaky", leaky), ("wall", wall), ("both", both))}
    n, steps = f["none"]["n"], none["analysis"].steps

    text = f"The four reruns start from the same {n} trials and run {steps:,} steps."
    found = []
    if f["wall"]["pinned"] < f["none"]["pinned"] and f["both"]["pinned"] < f["leaky"]["pinned"]:
        found.append("the saturation cost leaves fewer actors pinned, with either critic")
    if f["leaky"]["flat"] < f["none"]["flat"] and f["both"]["flat"] < f["wall"]["flat"]:
        found.append("the leaky critic goes flat less often, with either actor")
    for i, finding in enumerate(found):
        text += (" Their counts show it: " if i == 0 else " And ") + finding + "."
    if f["both"]["still"] == 0 and min(f[c]["still"] for c in ("none", "leaky", "wall")) > 0:
        text += " Only with both changes does every trial keep changing."
    if max(c["above"] for c in f.values()) == 0:
        ever = sum(c["ever"] for c in f.values())
        text += (" None of them scores above 0 at the last evaluation, with a remedy or "
                 "without."
                 + (f" Of the {4 * n} runs, {ever} did at an earlier one and fell back."
                    if ever else "")
                 + " Whether a remedied actor holds the goal over a full run is an experiment "
                   "of its own.")
    return text


def _goal_clause(stored: dict, n: int) -> str:
    """Whether freed actors earn more than an actor at rest, which scores exactly 0 on the
    sparse reward from the hanging start (no action cost, never in the upright band):
    only the goal pays for the action cost. Empty for other rewards."""
    if stored["analysis"].experiment.task.reward != "sparse":
        return ""
    above, ever = _above_zero(stored)
    if above == 0 and ever == 0:
        return (f" Yet none of the {n} scores above the 0 of an actor at rest at any "
                f"evaluation: off the rail, they have not found the goal in these "
                f"{stored['analysis'].steps:,} steps.")
    if above == 0:
        return (f" Yet none of the {n} scores above the 0 of an actor at rest at the last "
                f"evaluation; {ever} did at an earlier one and fell back.")
    verb, their = ("scores", "its") if above == 1 else ("score", "their")
    return (f" {above} of the {n} {verb} above the 0 of an actor at rest, earning more at the "
            f"goal than {their} actions cost.")


def rerun_matches(stored: dict, result) -> str:
    """Whether the analysis's reruns scored exactly what the stored full-profile trials of
    the same experiment scored at every evaluation they share (the reruns are those trials'
    first steps): "equal" or "differ"; "other machine" where a trial's group ran on another
    processor model than the analysis (float rounding differs between models, so runs part
    after a few updates and are not comparable to the bit); "changed" where the analysis
    changed the agent (its ``overrides``); "not shown" where `result` is not the full
    profile's or holds none of the trials. Only the trials both hold are compared (a full
    result still being produced may hold some of them)."""
    rerun = [int(t) for t in stored["trials"]]
    trials = [t for t in rerun if t in result.trials]
    if result.experiment.profile != "full" or not trials:
        return "not shown"
    analysis = stored.get("analysis")
    if analysis is not None and analysis.experiment.agent != result.experiment.agent:
        return "changed"
    if result.processors(trials) != {processor_model(stored["manifest"].get("device"))}:
        return "other machine"
    rows = [result.trials.index(t) for t in trials]
    mine_rows = [rerun.index(t) for t in trials]
    shared = len(stored["eval_steps"])
    equal = (np.array_equal(result.eval_steps[:shared], stored["eval_steps"])
             and np.array_equal(result.test_returns[rows, :shared],
                                stored["test_returns"][mine_rows]))
    return "equal" if equal else "differ"


def rerun_phrase(matches: dict[str, str]) -> str:
    """What `rerun_matches` found for each analysis (label -> its answer), as sentences."""
    said = {
        "equal": "scored exactly what the full trials scored at every evaluation they share. "
                 "They are those trials' first steps",
        "differ": "did not score what the full trials scored. They are not those trials' "
                  "first steps",
        "other machine": "ran on another processor model than the full trials. Float rounding "
                         "differs there, so they part after a few updates: the same config "
                         "and seeds, not the same runs",
        "changed": "were not compared: they change the agent of the full trials they start "
                   "like",
        "not shown": "were not compared: the page does not show the full trials they rerun"}
    unknown = sorted(set(matches.values()) - set(said))
    if unknown:
        raise ValueError(f"matches: unknown answers {unknown}; allowed: {', '.join(said)}")
    parts = []
    for answer, words in said.items():
        labels = [k for k, v in matches.items() if v == answer]
        if labels:
            parts.append(f"The reruns of {', '.join(labels)} {words}.")
    return " ".join(parts)


def unchanged_rows(results: dict) -> list[dict[str, str]]:
    """Per setting (label -> result), how many trials' test episodes stayed the same to the
    bit over the later half of training (`measures.unchanged_over_later_half`), and from
    what step on (median over those trials); one row each."""
    rows = []
    for label, result in results.items():
        still = measures.unchanged_over_later_half(result)
        since = (f"{np.median(measures.unchanged_since(result)[still]):,.0f}"
                 if still.any() else "")
        rows.append({"run": label, "trials unchanged over the later half":
                     f"{int(still.sum())}/{len(still)}",
                     "unchanged from step (median)": since})
    return rows
