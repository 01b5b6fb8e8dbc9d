"""What the thesis's setting, taken literally, does on this pole: its trials' final
outcome set beside what the objective asks (the reward_objective analysis), and its final
policies' returns split into the handcrafted reward's terms, which says what they pay for.

Book-time only: a breakdown runs each final policy for one episode of its task on
dm_control, from a start that no training run used."""
from __future__ import annotations

import dataclasses

import numpy as np

from ddpg.book import measures
from ddpg.book.bridge import critic_estimates
from ddpg.book.tables import agree, whole
from ddpg.book.pilots import (HANGING_Q_TOLERANCE, hanging_return,
                              replay_value_of_constant_reward, trials_phrase, verdict_for)
from ddpg.experiments.loading import ExperimentNotRun, load_analysis, load_policies
from ddpg.experiments.registry import Registry
from ddpg.experiments.store import ExperimentResult
from ddpg.training.run_config import fresh_start_seed
from tasks import cartpole_dm
from tasks.rewards import handcrafted_terms, reward_parameters

# The terms that can only cost (each is minus a square or an absolute value), in the
# order the thesis writes them; the pole term is the one a policy can gain on.
COSTS = ("action", "position", "spin")


@dataclasses.dataclass(frozen=True)
class Breakdown:
    """One final policy's episode: each reward term summed over it, its return, how often
    its pole went over the top (`measures.turns`), whether it was ever upright, and how far
    from hanging it rose (degrees; 180 is upright)."""
    trial: int
    terms: dict
    episode_return: float
    turns: int
    swings_up: bool
    highest: float


def _handcrafted_parameters(task) -> dict:
    if task.reward != "handcrafted":
        raise ValueError(f"reward: a breakdown splits the handcrafted reward; the task has "
                         f"{task.reward!r}; allowed: 'handcrafted'")
    return {**reward_parameters("handcrafted"), **dict(task.reward_params)}


def breakdown(policy, seed: int) -> Breakdown:
    """`policy`'s return over one episode of its own task from `seed`'s start, by term."""
    task = policy.experiment.task
    params = _handcrafted_parameters(task)
    states, actions, total = cartpole_dm.episode_record(task, policy, seed)
    terms = {k: float(np.sum(v)) for k, v in handcrafted_terms(states, actions, **params).items()}
    angle = states[:, 1] / np.pi
    return Breakdown(policy.trial, terms, total, measures.turns(angle),
                     bool(np.any(np.abs(angle) < measures.UPRIGHT)),
                     float(180.0 * (1.0 - np.abs(angle).min())))


def breakdowns(name: str, profile: str, registry: Registry | None = None) -> dict[int, Breakdown]:
    """Trial -> the breakdown of its final policy, from the trial's fresh start."""
    return {t: breakdown(policy, fresh_start_seed(t))
            for t, policy in load_policies(name, profile, registry=registry).items()}


def hanging_terms(task) -> dict:
    """What hanging still, at rest, pays each term over the task's episode: the pole term
    at its lowest, nothing else but the shift."""
    params = _handcrafted_parameters(task)
    hanging = handcrafted_terms(np.array([0.0, -np.pi, 0.0, 0.0]), np.zeros(1), **params)
    return {k: float(v) * task.episode_length for k, v in hanging.items()}


def objective_sentence(result: ExperimentResult, analysis: dict | None) -> str:
    """What the analysis finds hanging still and the best swing-up worth on this task,
    over a test episode (undiscounted) and at the agent's discount; '' without one."""
    task, discount = result.experiment.task, result.experiment.agent.discount
    test = None if analysis is None else verdict_for(analysis, task, 1.0)
    learned = None if analysis is None else verdict_for(analysis, task, discount)
    if test is None or learned is None:
        return ""
    order = ("the order is reversed"
             if (test.swing_up > test.hanging) != (learned.swing_up > learned.hanging)
             else "the order is the same")
    return (f"Over a test episode, counted without discount as the tests count it, hanging "
            f"still scores {whole(test.hanging)} and the best swing-up that the optimiser "
            f"found scores {whole(test.swing_up)}; discounted at the critic's {discount:g}, "
            f"{order}: hanging still {learned.hanging:.1f} against {learned.swing_up:.1f}.")


def outcome_sentence(result: ExperimentResult, hanging: float | None) -> str:
    """The last evaluation's swing-ups, balances, median return and how many trials
    score below hanging still (when its return is known)."""
    o = measures.final_outcomes(result)
    n = len(o["return"])
    below = ("" if hanging is None else
             f", and {int((o['return'] < hanging).sum())} of {n} score below hanging still")
    return (f"At the last evaluation {int(o['swings_up'].sum())} of "
            f"{trials_phrase(result)} swing the pole up and {int(o['balances'].sum())} "
            f"hold it; the median final test return is {whole(np.median(o['return']))}{below}.")


def breakdown_sentence(found: dict[int, Breakdown], task) -> str:
    """The final policies' returns by term, against what hanging still pays each, as the
    medians over trials; and their turns over the top."""
    if not found:
        return ""
    hanging = hanging_terms(task)
    rows = list(found.values())

    def median_excess(term):
        return float(np.median([b.terms[term] - hanging[term] for b in rows]))

    gain = median_excess("pole")
    costs = sorted(((median_excess(t), t) for t in COSTS))  # the largest cost first
    turns = np.array([b.turns for b in rows])
    highest = np.array([b.highest for b in rows])
    # Said only where it holds for every trial: the pole leaves the bottom (measures.BOTTOM)
    # but neither turns nor comes up, and the spin term costs more than the height gains.
    bottom = 180.0 * (1.0 - measures.BOTTOM)
    swinging = all(not b.swings_up and b.turns == 0 and b.highest > bottom
                   and hanging["spin"] - b.terms["spin"] > b.terms["pole"] - hanging["pole"]
                   for b in rows)
    return (f"Run again for one episode from a start no training used, the final policies "
            f"score a median {whole(np.median([b.episode_return for b in rows]))}. Against "
            f"hanging still, the pole term gains them {whole(gain)} (medians over trials, summed "
            f"over the episode), and the costs are "
            + ", ".join(f"{whole(-c)} for the {t} term" for c, t in costs)
            + ". " + (f"None of their poles goes over the top in the episode" if turns.max() == 0
                      else f"Their poles go over the top {np.median(turns):g} "
                           f"{agree(np.median(turns), 'time', 'times')} in the episode (median; "
                           f"{turns.min()} to {turns.max()})")
            + f", and they rise at most {np.median(highest):.0f} degrees from hanging (median; "
            f"{highest.min():.0f} to {highest.max():.0f})."
            + (" Each swings its pole about the bottom without bringing it over the top, and "
               "pays the spin term more for the pole's speed than the height gains it."
               if swinging else ""))


def critic_sentence(result: ExperimentResult, analysis: dict | None) -> str:
    """What the critic estimates at the end, beside what an exact critic over the replay
    memory would give a constant reward at hanging still's rate and at the final test
    returns' median rate; and the best training episode (noise on) beside the analysis's
    swing-up. '' where the result lacks the metrics or the analysis the setting."""
    metrics = result.metrics
    test = None if analysis is None else verdict_for(analysis, result.experiment.task, 1.0)
    if test is None or "metric_q_mean" not in metrics or "train_returns" not in metrics:
        return ""
    task, agent = result.experiment.task, result.experiment.agent
    estimate = float(critic_estimates(result)[1][-1])
    if not np.isfinite(estimate):  # a run still in its warm-up has no estimate yet
        return ""

    def worth(episode_return):
        return replay_value_of_constant_reward(episode_return / task.episode_length,
                                               task.episode_length, agent.discount,
                                               agent.time_limit)

    final = float(np.median(measures.final_outcomes(result)["return"]))
    own, hanging = worth(final), worth(test.hanging)
    episodes = metrics["train_returns"]  # (trials, episodes)
    text = (f"At the end the critic's median mean estimate on its minibatches is "
            f"{estimate:.1f}. Suppose every step paid the same reward, and the critic were "
            f"exact over a replay memory it samples evenly. At the rate of the median final "
            f"test return it would estimate {own:.1f}, and at hanging still's "
            f"{hanging:.1f}. Those are averages over the memory's steps, so they differ from "
            f"the values at an episode's start. The best of the "
            f"{episodes.shape[0]} x {episodes.shape[1]:,} training episodes, noise on, scores "
            f"{whole(np.nanmax(episodes))}, against {whole(test.swing_up)} for the swing-up.")
    if abs(estimate - own) <= HANGING_Q_TOLERANCE * max(abs(own), 1.0) and own < hanging:
        text += (f" Within {HANGING_Q_TOLERANCE:.0%}, then, the critic values the policy the "
                 "agent follows, and that policy is worth less than hanging still: what fails "
                 "is the search for a better policy, not the critic's estimate of this one.")
    return text


def literal_parts(result: ExperimentResult, analysis: dict | None,
                  found: dict[int, Breakdown]) -> dict[str, str]:
    """The sentences above for the literal setting's result, by what they say: the
    objective, the outcome, the split by term (where `found` has breakdowns) and the
    critic ('' for a part the results cannot give)."""
    task = result.experiment.task
    hanging = None if analysis is None else hanging_return(analysis, task)
    return {"objective": objective_sentence(result, analysis),
            "outcome": outcome_sentence(result, hanging),
            "split": breakdown_sentence(found, task),
            "critic": critic_sentence(result, analysis)}


def chapter_parts(shown, split: bool = True) -> dict[str, str]:
    """`literal_parts` for a chapter's shown literal result (`book.results`), with the
    reward_objective analysis where it is stored; `split`: run the final policies for the
    split by term (an episode per trial), or leave it out."""
    try:
        analysis = load_analysis("reward_objective")
    except ExperimentNotRun:
        analysis = None
    name = shown.result.experiment.name
    return literal_parts(shown.result, analysis, breakdowns(name, shown.profile) if split else {})
