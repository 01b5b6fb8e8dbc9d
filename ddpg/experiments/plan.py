"""What to run next, and what fits in the hours a machine has: a suite's missing trials
in groups, in the suite's order, each with the wall time it should take at the speed
stored groups have run at on this machine's model.

A suite produced over many sittings (evenings on a laptop, a cluster's short queue) is
made of trial groups, and a group that has not finished when the machine is taken back
leaves only a checkpoint. So a plan starts a group only when the time left covers the
group's estimate, and it cuts the missing trials into the same groups each time it is
asked (consecutive trials, in order), so that an interrupted group is the next plan's
first group again and resumes from its checkpoint.
"""
from __future__ import annotations

import dataclasses
import math

from ddpg.experiments import progress
from ddpg.experiments.progress import Progress, Rate
from ddpg.experiments.trials import format_trials


@dataclasses.dataclass(frozen=True)
class Group:
    """One group of trials to run, with its estimate (None where no rate is known)."""

    name: str
    trials: tuple[int, ...]
    steps: int              # environment steps per trial
    seconds: float | None
    rate: Rate | None       # the measured rate the estimate is taken at
    rate_source: str        # whose stored groups measured it, in words
    busy: tuple[int, ...] = ()  # its trials that a run holds now (`trials.trials_being_run`)
    warmup_steps: int = 0   # steps per trial before the first update
    slowest_seconds: float | None = None  # at the slowest pooled group's rate

    @property
    def planned_seconds(self) -> float | None:
        """What the plan counts the group as taking: the estimate at the slowest pooled
        group's rate where that is longer. A slow host of a model name overruns the pooled
        estimate, and a group cut off by the end of a machine's time is lost."""
        if self.seconds is None:
            return None
        return max(self.seconds, self.slowest_seconds or 0.0)

    @property
    def seed_steps(self) -> int:
        return len(self.trials) * self.steps

    @property
    def learning_seed_steps(self) -> int:
        return len(self.trials) * progress.learning_steps(self.steps, self.warmup_steps)


def missing_trials(row: Progress) -> tuple[int, ...]:
    """The declared trials (0 .. declared-1) that no stored group holds."""
    stored = {t for group in row.groups for t in group.get("trials") or ()}
    return tuple(t for t in range(row.trials_declared) if t not in stored)


def chunks(trials: tuple[int, ...], size: int) -> list[tuple[int, ...]]:
    """`trials` cut into groups of `size` consecutive entries, in order (the last may be
    smaller)."""
    if size < 1:
        raise ValueError(f"--group: must be a whole number >= 1, got {size!r}")
    return [trials[i:i + size] for i in range(0, len(trials), size)]


def group_seconds(trials: int, steps: int, rate: Rate, devices: int,
                  warmup_steps: int = 0) -> float:
    """The wall time of a group of `trials` seeds of `steps` steps, the first
    `warmup_steps` of each without updates, at `rate` (per second over a machine of
    `devices` devices, as stored groups that filled them ran; `Rate.seconds_for`: the
    learning steps at the learning rate, the warm-up free). Each device runs its seeds one
    after another, so a group takes as long as its fullest device: ceil(trials / devices)
    seeds' worth at the per-device rate."""
    seeds = math.ceil(trials / devices)
    learning = progress.learning_steps(steps, warmup_steps)
    return rate.seconds_for(seeds * steps, seeds * learning) * devices


def plan(rows: list[Progress], size: int, model: str | None, devices: int,
         known: tuple[Progress, ...] = ()) -> list[Group]:
    """Every missing trial of `rows`, in their order, as groups of `size` trials, with
    estimates for a machine of `devices` CPU cores of `model` (None: not a CPU, and no
    estimates: an accelerator runs a device's seeds side by side, see `ddpg.training.seed_layout`);
    `known`: other profiles' rows, whose groups rate experiments of their shape."""
    groups = []
    for row in rows:
        rate, source = progress.rate_for(row, rows, model, known) if model else (None, "estimates are for the CPU only")
        for trials in chunks(missing_trials(row), size):
            seconds = None if rate is None else group_seconds(len(trials), row.steps, rate,
                                                              devices, row.warmup_steps)
            slowest = None if rate is None else group_seconds(
                len(trials), row.steps, rate.at_slowest(), devices, row.warmup_steps)
            groups.append(Group(row.name, trials, row.steps, seconds, rate, source,
                                warmup_steps=row.warmup_steps, slowest_seconds=slowest))
    return groups


def fitting(groups: list[Group], seconds: float) -> list[Group]:
    """The groups, from the first, whose planned times (`Group.planned_seconds`) add up to
    at most `seconds`, passing over those being run now (elsewhere); the plan keeps the
    suite's order, so it stops at the first group that does not fit (or whose time is
    unknown) rather than jump ahead to a smaller one."""
    chosen, total = [], 0.0
    for group in groups:
        if group.busy:
            continue
        if group.planned_seconds is None or total + group.planned_seconds > seconds:
            break
        chosen.append(group)
        total += group.planned_seconds
    return chosen


@dataclasses.dataclass
class Pace:
    """How the groups a `plan --run` has run compare with their estimates, to price the
    groups still to come on this machine as it runs now. The stored rate is pooled over
    every group of this CPU model, and hosts of one model name have run twice as fast as
    each other, so the first group of a run says more about the rest than the pool does.

    Only a group that started from nothing counts (one resumed from a checkpoint took
    less than its estimate for that reason alone), and the slowest ratio seen is the one
    applied: a run never starts a group on the strength of its fastest one. Before any
    group has counted, a group is priced at its planned time (`Group.planned_seconds`)."""
    ratios: list[float] = dataclasses.field(default_factory=list)

    def observe(self, group: Group, record: dict) -> float | None:
        """Take in `group`'s stored record (its manifest "groups" entry); the ratio of its
        wall time to its estimate, or None where it does not count."""
        if group.seconds is None or record.get("resumed_from_step", 0):
            return None
        ratio = float(record["wall_time_s"]) / group.seconds
        self.ratios.append(ratio)
        return ratio

    @property
    def factor(self) -> float:
        return max(self.ratios, default=1.0)

    def seconds(self, group: Group) -> float | None:
        """`group`'s estimate at this run's pace (None where it has none)."""
        if group.seconds is None:
            return None
        return group.seconds * self.factor if self.ratios else group.planned_seconds


# The planned time is named beside the estimate where it is longer by more than this.
SLOWER = 1.1


def describe(group: Group, profile: str) -> str:
    """One line of the plan: the command that runs the group, and its estimate."""
    command = f"python -m ddpg run {group.name} --profile {profile} --trials {format_trials(group.trials)}"
    if group.busy:
        return f"{command}  (being run now: trials {format_trials(group.busy)})"
    if group.seconds is None:
        return f"{command}  ({group.seed_steps:,} seed-steps; time unknown: {group.rate_source})"
    rate, learning = group.rate, group.learning_seed_steps
    if not rate.prices_learning(learning):
        speed = f" at {rate.seed_steps_per_s:,.0f} seed-steps/s"
    elif learning < group.seed_steps:
        # The warm-up's steps do no update and are counted free (`Rate.seconds_for`).
        speed = (f": {learning:,} of them after the warm-up, at "
                 f"{rate.learning_steps_per_s:,.0f} such seed-steps/s")
    else:
        speed = f" at {rate.learning_steps_per_s:,.0f} seed-steps/s"
    slowest = ""
    if group.planned_seconds > SLOWER * group.seconds:
        slowest = (f"; planned at {group.planned_seconds / 60:.0f} min, the pace of the "
                   f"slowest of those {rate.groups} groups")
    return (f"{command}  ({group.seed_steps:,} seed-steps, about {group.seconds / 60:.0f} min"
            f"{speed}, {group.rate_source}{slowest})")
