"""What the book shows of the pilot curves that chose the task setting of the thesis's
experiments: each candidate's trials, the rule that chose among them, and the budgets read
off the chosen pilot. It reads stored results only."""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from ddpg.agents.config import DDPGConfig
from ddpg.book.bridge import critic_estimates
from ddpg.book.tables import whole
from ddpg.book.measures import (final_outcomes, late_balance_share, trial_returns,
                                turns_over_top)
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


def _differs_from_table_4_1(experiment: Experiment) -> str:
    """The agent's fields that differ from Table 4.1's (the DDPG defaults), as text."""
    table = DDPGConfig()
    changed = [f"{f.name} {getattr(experiment.agent, f.name)!r}" for f in dataclasses.fields(table)
               if getattr(experiment.agent, f.name) != getattr(table, f.name)]
    return ", ".join(changed) or "nothing"


def pilot_table(rows: list[PilotRow]):
    import pandas as pd

    from ddpg.book import budgets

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
    """The budget the rule of `ddpg.book.budgets` gives each experiment of the recorded setting
    that runs on the setting pilot's own reward: where that pilot's median curve has
    stopped moving (`budgets.MAX_BUDGET` while it still moves; at least the experiment's
    own warm-up plus `budgets.ROUND_TO`, as the rule says). An experiment with a reward of
    its own (the sparse ones) has no pilot curve of its reward, so it is not in the
    answer. Empty while no setting is recorded or its pilot has no result."""
    from ddpg.book import budgets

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
    from ddpg.book import budgets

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
    from ddpg.book import budgets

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
    from ddpg.book import budgets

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
