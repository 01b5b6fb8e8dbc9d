"""What the book shows of the pilot curves that chose the task setting of the thesis's
experiments: each candidate's trials, and the rule that chose among them (the budgets read
off the chosen pilot are `ddpg.book.budgets`'). It reads stored results only."""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from ddpg.agents.config import DDPGConfig
from ddpg.book.bridge import critic_estimates
from ddpg.book.claims import REWARD_NAMES
from ddpg.book.tables import TABLE_4_1_ROWS, agree, whole
from ddpg.book.measures import final_outcomes, late_balance_share, turns_over_top
from ddpg.book.reward_objective import Verdict, verdicts
from ddpg.experiments.loading import load_stored
from ddpg.experiments.registry import Experiment, Registry, load_registry
from ddpg.experiments.store import DamagedResult, ExperimentResult
from tasks.rewards import reward_parameters


# The candidate task settings for the thesis's experiments, in order of preference: the
# thesis's reward at the author's own 0.05 s step, the handcrafted reward at the largest
# feasible spin weight, and the sparse reward of Figure 5.9. Then the deviations: a
# candidate run with the one Table 4.1 setting the bridge names as what stops learning.
_BOOK = load_registry().book  # experiments.yaml's ``book`` lists them
PILOTS = _BOOK.pilots
DEVIATION_PILOTS = _BOOK.deviation_pilots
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
        """Per trial at the end: return, swung up, held (`ddpg.book.measures.final_outcomes`)."""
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


def _changed_fields(experiment: Experiment) -> list[tuple[str, object, object]]:
    """The agent's fields that differ from Table 4.1's (the DDPG defaults): each name with
    its value here and its default."""
    table = DDPGConfig()
    return [(f.name, getattr(experiment.agent, f.name), getattr(table, f.name))
            for f in dataclasses.fields(table)
            if getattr(experiment.agent, f.name) != getattr(table, f.name)]


def _differs_from_table_4_1(experiment: Experiment) -> str:
    """The agent's fields that differ from Table 4.1's, as a table's cell: each by its row of
    Table 4.1 ("Critic weight decay 0"), a field that the table lacks by its name."""
    labels = {field: label for label, field, _ in TABLE_4_1_ROWS}
    return ", ".join(f"{labels.get(name, name)} {_value(v)}"
                     for name, v, _ in _changed_fields(experiment)) or "nothing"


def _value(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def differs_in_words(experiment: Experiment) -> str:
    """The same, as prose names it: each field by its row of Table 4.1, with both values
    ("the critic weight decay, 0 in place of Table 4.1's 0.01"), a field that the table
    lacks by its name."""
    labels = {field: label for label, field, _ in TABLE_4_1_ROWS}

    def one(name, v, default):
        default = _value(default)
        if name not in labels:  # a value of the author's code, not of the table
            return f"{name}, {_value(v)} in place of the default {default}"
        return (f"the {labels[name][0].lower() + labels[name][1:]}, {_value(v)} in place of "
                f"Table 4.1's {default}")

    parts = [one(*change) for change in _changed_fields(experiment)]
    return ("; ".join(parts[:-1]) + "; and " if len(parts) > 1 else "") + parts[-1] \
        if parts else "nothing"


def reference_setting(registry: Registry | None = None) -> tuple[str, str]:
    """The chosen setting, as the implementation chapter and the conclusion both say it:
    what the reference's declared experiment changes from Table 4.1 (`differs_in_words`),
    and the name of the reward it trains on."""
    reference = (registry or load_registry()).resolve("baseline", "full")
    reward = reference.task.reward
    return differs_in_words(reference), REWARD_NAMES.get(reward, reward)


def title_of(experiment: Experiment) -> str:
    """An experiment's title, as the middle of a sentence names it."""
    return experiment.title[0].lower() + experiment.title[1:]


def pilot_table(rows: list[PilotRow], analysis: dict | None = None):
    """Each pilot's setting and, where it has run, how its trials end, beside what hanging
    still scores there (from the reward_objective `analysis`, where given)."""
    import pandas as pd

    table = []
    for row in rows:
        # Rows by what each pilot is (its title); the status chapter maps titles to names.
        entry = {"setting": row.experiment.title,
                 "Table 4.1 but": _differs_from_table_4_1(row.experiment) if row.deviation else ""}
        hanging = None if analysis is None else hanging_return(analysis, row.experiment.task)
        entry["hanging still scores"] = "" if hanging is None else whole(hanging)
        if row.result is None:
            entry.update({"trials": f"damaged ({row.problem})" if row.problem else "not run yet",
                          "median final return": "", "swing up / hold at the end": "",
                          "turns over the top at the end": "", "held in the later half": ""})
        else:
            o, stored = row.outcomes, row.result
            n = len(o["return"])
            entry.update({"trials": str(n) if stored.complete
                          else f"{n} of {stored.trials_declared}",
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
                              f"{share:.0%}" for share in late_balance_share(stored))})
        table.append(entry)
    columns = ["setting", "Table 4.1 but", "trials", "swing up / hold at the end",
               "median final return", "hanging still scores", "turns over the top at the end",
               "held in the later half"]
    return pd.DataFrame(table)[columns].set_index("setting")


def trials_phrase(result: ExperimentResult) -> str:
    """'10 trials', or 'the 4 trials run so far (of 10)' for a partial result."""
    n = len(result.trials)
    return (f"{n} trials" if result.complete
            else f"the {n} trials run so far (of {result.trials_declared})")


def _named(rows: list[PilotRow], of: int) -> str:
    """One pilot by its title; several by their count (their titles are the table's)."""
    return title_of(rows[0].experiment) if len(rows) == 1 else f"{len(rows)} of the {of} pilots"


def pilot_findings(rows: list[PilotRow]) -> str:
    """How the pilots that have run end, in short: on how many no trial holds the pole at
    the end, and, per pilot where some do, how many swing it up and hold it. The numbers
    of every pilot are `pilot_table`'s."""
    run = [r for r in rows if r.result is not None]
    if not run:
        return "No pilot setting has run yet."
    held = [r for r in run if r.outcomes["balances"].sum() > 0]
    parts = []
    if len(held) < len(run):
        parts.append(f"On {len(run) - len(held)} of the {len(run)} pilots run, no trial holds "
                     "the pole at the end.")
    for row in held:
        o = row.outcomes
        holds = int(o["balances"].sum())
        parts.append(f"With {title_of(row.experiment)}, {int(o['swings_up'].sum())} of "
                     f"{trials_phrase(row.result)} swing the pole up at the end and {holds} "
                     f"{agree(holds, 'holds', 'hold')} it.")
    return " ".join(parts)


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


def _critic_readings(rows: list[PilotRow], analysis: dict):
    """Per pilot that has run and whose setting the analysis holds: (row, the critic's
    median mean estimate on its minibatches at the end, what hanging still is worth there
    to an exact critic over the replay memory, whether they agree, and whether the analysis
    finds a swing-up worth more)."""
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
        agrees = abs(estimate - worth) <= HANGING_Q_TOLERANCE * max(abs(worth), 1.0)
        verdict = verdict_for(analysis, task, agent.discount)
        yield row, estimate, worth, agrees, verdict is not None and verdict.asks_for_swing_up


def pilot_critic_table(rows: list[PilotRow], analysis: dict | None):
    """`_critic_readings` as a table, one row per pilot."""
    import pandas as pd

    readings = [] if analysis is None else list(_critic_readings(rows, analysis))
    table = [{"setting": row.experiment.title, "critic's mean Q at the end": f"{q:.1f}",
              "hanging still's worth": f"{worth:.1f}",
              f"within {HANGING_Q_TOLERANCE:.0%}": "yes" if agrees else "no",
              "a swing-up worth more": "yes" if better else "no"}
             for row, q, worth, agrees, better in readings]
    columns = ["setting", "critic's mean Q at the end", "hanging still's worth",
               f"within {HANGING_Q_TOLERANCE:.0%}", "a swing-up worth more"]
    return pd.DataFrame(table, columns=columns).set_index("setting")


def pilot_critic_finding(rows: list[PilotRow], analysis: dict | None) -> str:
    """Where the critic's estimate at the end agrees with what hanging still is worth to an
    exact critic over the replay memory (`replay_value_of_constant_reward`, from the
    analysis's hanging-still return; HANGING_Q_TOLERANCE), the critic has learned the value
    of staying down: the agent is in that optimum, local where the analysis finds a better
    swing-up. The numbers are `pilot_critic_table`'s."""
    if analysis is None:
        return ""
    readings = list(_critic_readings(rows, analysis))
    if not readings:
        return ""
    agreeing = [row for row, _, _, agrees, _ in readings if agrees]
    worth_more = [row for row, _, _, agrees, better in readings if agrees and better]
    if not agreeing:
        return "On none do they agree: no pilot's critic is valuing hanging still."
    text = (f"The critic's estimate at the end is within {HANGING_Q_TOLERANCE:.0%} of hanging "
            f"still's worth on {_named(agreeing, len(readings))}. There the critic has learned "
            "the value of staying down, and the policy it values is the one the agent follows.")
    if worth_more:
        where = ("there" if len(worth_more) == len(agreeing)
                 else f"on {_named(worth_more, len(readings))}")
        text += (" What fails is not the critic's estimate but the search for a better policy, "
                 f"since the analysis finds a swing-up worth more {where}.")
    return text


def _exploration_readings(rows: list[PilotRow], analysis: dict):
    """Per pilot that has run and whose setting the analysis holds: (row, the best return
    of any training episode with exploration noise on, the training episodes (trials,
    episodes), the analysis's verdict over the same episode, undiscounted)."""
    for row in rows:
        result = row.result
        if result is None or "train_returns" not in result.metrics:
            continue
        verdict = verdict_for(analysis, row.experiment.task, 1.0)
        if verdict is None:
            continue
        episodes = result.metrics["train_returns"]  # (trials, episodes)
        yield row, float(np.nanmax(episodes)), episodes.shape, verdict


def _short_of_halfway(best: float, verdict: Verdict) -> bool:
    """Whether the best training episode did not come halfway from hanging still to the
    analysis's best swing-up."""
    return best < (verdict.swing_up + verdict.hanging) / 2


def pilot_exploration_table(rows: list[PilotRow], analysis: dict | None):
    """`_exploration_readings` as a table, one row per pilot."""
    import pandas as pd

    readings = [] if analysis is None else list(_exploration_readings(rows, analysis))
    table = [{"setting": row.experiment.title, "best training episode": whole(best),
              "episodes (trials x each)": f"{shape[0]} x {shape[1]:,}",
              "best swing-up found": whole(v.swing_up), "hanging still": whole(v.hanging),
              "halfway to the swing-up": "no" if _short_of_halfway(best, v) else "yes"}
             for row, best, shape, v in readings]
    return pd.DataFrame(table, columns=["setting", "best training episode",
                                        "episodes (trials x each)", "best swing-up found",
                                        "hanging still", "halfway to the swing-up"]) \
        .set_index("setting")


def pilot_exploration_finding(rows: list[PilotRow], analysis: dict | None) -> str:
    """On which pilots no training episode (exploration noise on) came halfway from hanging
    still to the analysis's best swing-up over the same episode, undiscounted. The numbers
    are `pilot_exploration_table`'s."""
    if analysis is None:
        return ""
    readings = list(_exploration_readings(rows, analysis))
    short = [row for row, best, _, v in readings if _short_of_halfway(best, v)]
    if not readings:
        return ""
    if not short:
        return ("On every pilot, some training episode came at least halfway from hanging "
                "still to the swing-up.")
    return (f"On {_named(short, len(readings))}, no training episode came halfway from hanging "
            "still to the swing-up. In all that training, exploration produced no episode near "
            "the swing-up's return there, so the critic was never trained on anything like it.")


def pilot_choice(rows: list[PilotRow]) -> tuple[PilotRow | None, str]:
    """The task setting the evaluation should use, and why, by the stated rule: the first
    candidate (PILOTS, in order) on which Table 4.1 learns; failing all, the first
    deviation that learns. None, with what is missing, while that cannot be decided."""
    def complete(row):
        return row.result is not None and row.result.complete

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
            return row, f"Table 4.1 learns the swing-up on {title_of(row.experiment)}: {held(row)}."
        if row.verdict is None:
            return None, (f"No choice yet: Table 4.1 has learned on no candidate before "
                          f"{title_of(row.experiment)}, which {pending(row)}.")
    none = f"Table 4.1 learns on none of the {len(candidates)} candidates"
    for row in (r for r in rows if r.deviation):
        if row.learns:
            return row, (f"{none}. It learns on a deviation, {title_of(row.experiment)}: "
                         f"{held(row)}. That setting differs from Table 4.1 in "
                         f"{differs_in_words(row.experiment)}. The book names the setting as "
                         "a deviation from the thesis.")
        if row.verdict is None:
            return None, (f"No choice yet: {none}, nor on any deviation before "
                          f"{title_of(row.experiment)}, which {pending(row)}.")
    deviations = [r for r in rows if r.deviation]
    return None, f"{none}, nor on any of the {len(deviations)} deviations."


def setting_check(registry: Registry, rows: list[PilotRow]) -> str:
    """Whether experiments.yaml's `setting` is the pilot rule's choice, as a sentence (its
    experiments are the status page's glossary; its reason, experiments.yaml's own words)."""
    chosen = pilot_choice(rows)[0]
    chosen_name = None if chosen is None else chosen.experiment.name
    declared = registry.setting
    if declared is None:
        if chosen_name is None:
            return ("experiments.yaml records no setting yet, so the thesis's experiments run "
                    "on the tasks they declare.")
        return (f"The rule has chosen {title_of(chosen.experiment)}, but experiments.yaml does "
                "not record it yet. The thesis's experiments still run on the tasks they declare.")
    if declared.pilot != chosen_name:
        title = title_of(registry.resolve(declared.pilot, "pilot"))
        return (f"experiments.yaml records {title} as the setting, which is not the rule's "
                f"choice ({'none yet' if chosen is None else title_of(chosen.experiment)}). "
                f"Its {len(declared.experiments)} experiments run on a setting the pilots do not "
                "support.")
    return f"experiments.yaml records it as the setting of {len(declared.experiments)} experiments."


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
