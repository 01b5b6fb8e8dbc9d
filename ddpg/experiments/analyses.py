"""Declared analyses: specified in experiments.yaml under ``analyses``, run once with
``python -m ddpg analyse NAME`` (`ddpg.experiments.analysis_run`), stored under
results/analysis/NAME/ with a manifest, and loaded by the book through
`ddpg.experiments.loading.load_analysis`. This module only resolves and validates them.

``reward_objective`` asks of the task itself (no learning), for every reward, discount and
control step it lists, whether the optimum of the discounted objective swings the pole up
(`tasks.objective`).

``critic_ranking`` asks a learner's critic which action it ranks highest where its actor
acts. A stored result keeps only what acts (`ddpg.training.outputs.NETWORKS`), so that
cannot be read from it. The analysis trains the named trials of the experiment's
full-profile config for `steps` steps (a seed's run does not depend on the budget: its
first `steps` steps are the full trial's, which the stored test returns let a reader
check), or that config with agent fields changed (``overrides``: the same seeds with one
thing different, a remedy tried). It then runs each final actor for one episode from a
start no training run used (`ddpg.training.run_config.fresh_start_seed`), and on every
state evaluates the critic, in inference mode, on a grid of actions over [-1, 1] and on
the actor's own action (`ddpg.experiments.analysis_run.critic_values`).
`ddpg.book.forensics.dead_critics` reads what it stored.

``exploration_reach`` asks how often the warm-up's exploration brings the pole into the
sparse reward's band (the premise of the thesis's section 5.4). It replays, exactly as
training does (the same seeds, the same compiled step, no update), the whole warm-up of
an experiment's trials, and a number of episodes of each other exploration it names (an
agent override: the stable-baselines3 reading of the noise, uniform random actions). Per
episode it keeps the steps in the band, the return, and the pole's closest approach to
upright; `ddpg.book.forensics.exploration` reads what it stored.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ddpg.agents.config import DDPGConfig
from ddpg.hashing import Declared
from tasks import objective
from tasks.config import TaskConfig
from tasks.rewards import make_reward

# Bumped whenever the search or the scoring changes what a stored result would hold.
ANALYSIS_VERSION = 1
KINDS = ("reward_objective", "critic_ranking", "exploration_reach")
SPEC_FIELDS = ("kind", "title", "control_timesteps", "episode_seconds", "discounts", "rewards",
               "search", "seed")


@dataclasses.dataclass(frozen=True)
class Analysis(Declared):
    """One resolved reward_objective analysis: its settings and their hash."""

    command_verb = "analyse"

    name: str
    title: str
    control_timesteps: tuple[float, ...]
    episode_seconds: float
    discounts: tuple[float, ...]
    rewards: tuple[tuple[str, tuple[tuple[str, float], ...]], ...]
    search: objective.SearchConfig
    seed: int

    def config_dict(self) -> dict:
        return {"analysis": self.name, "version": ANALYSIS_VERSION,
                "control_timesteps": list(self.control_timesteps),
                "episode_seconds": self.episode_seconds, "discounts": list(self.discounts),
                "rewards": [{"reward": r, "params": dict(p)} for r, p in self.rewards],
                "search": dataclasses.asdict(self.search), "seed": self.seed}


    def task(self, control_timestep: float) -> TaskConfig:
        return TaskConfig(control_timestep=control_timestep,
                          episode_length=int(round(self.episode_seconds / control_timestep)))

    def settings(self) -> list[objective.Setting]:
        """Rewards outermost, discounts innermost: index = reward * len(discounts) + gamma."""
        return [objective.Setting(r, dict(p), g) for r, p in self.rewards for g in self.discounts]


def resolve(name: str, spec: Any, where: str, registry=None):
    """Validate one entry of ``analyses``; errors name the field and what it allows. A
    ``critic_ranking`` analysis names an experiment, which `registry` resolves."""
    def error(field, message):
        return ValueError(f"{where}: analysis {name!r}: {field}: {message}")

    if not isinstance(spec, dict):
        raise error("(entry)", "must be a mapping")
    if spec.get("kind") in ("critic_ranking", "exploration_reach"):
        if registry is None:
            raise error("experiment", f"a {spec['kind']} analysis needs the registry that "
                                      "declares its experiment")
        if spec["kind"] == "exploration_reach":
            return resolve_exploration_reach(name, spec, where, registry)
        return resolve_critic_ranking(name, spec, where, registry)
    for key in spec:
        if key not in SPEC_FIELDS:
            raise error(key, f"unknown field; allowed: {', '.join(SPEC_FIELDS)}")
    for key in SPEC_FIELDS:
        if key not in spec and key not in ("title", "search", "seed"):
            raise error(key, "missing")
    if spec["kind"] not in KINDS:
        raise error("kind", f"unknown {spec['kind']!r}; allowed: {', '.join(KINDS)}")
    steps = spec["control_timesteps"]
    if not isinstance(steps, list) or not steps:
        raise error("control_timesteps", "must be a non-empty list of seconds")
    for step in steps:
        try:
            task = TaskConfig(control_timestep=step)
        except ValueError as e:
            raise error("control_timesteps", str(e)) from None
        ratio = spec["episode_seconds"] / task.control_timestep
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise error("episode_seconds", f"must be a whole number of control steps of {step} s")
    discounts = spec["discounts"]
    if not isinstance(discounts, list) or not discounts or not all(
            isinstance(g, (int, float)) and 0 < g <= 1 for g in discounts):
        raise error("discounts", f"must be a non-empty list of numbers in (0, 1], got {discounts!r}")
    rewards = []
    for entry in spec["rewards"] or []:
        if not isinstance(entry, dict) or "reward" not in entry or set(entry) - {"reward", "params"}:
            raise error("rewards", f"each entry needs reward (and optional params), got {entry!r}")
        params = entry.get("params") or {}
        try:
            make_reward(entry["reward"], params)
        except ValueError as e:
            raise error("rewards", str(e)) from None
        rewards.append((entry["reward"], tuple(sorted((k, float(v)) for k, v in params.items()))))
    if not rewards:
        raise error("rewards", "must list at least one reward")
    search_spec = spec.get("search") or {}
    fields = {f.name for f in dataclasses.fields(objective.SearchConfig)}
    for key in search_spec:
        if key not in fields:
            raise error("search", f"unknown field {key!r}; allowed: {', '.join(sorted(fields))}")
    search = objective.SearchConfig(**search_spec)
    if search.elites >= search.population or search.elites < 2:
        raise error("search", "elites must be at least 2 and fewer than population")
    return Analysis(name=name, title=str(spec.get("title", name)),
                    control_timesteps=tuple(float(s) for s in steps),
                    episode_seconds=float(spec["episode_seconds"]),
                    discounts=tuple(float(g) for g in discounts), rewards=tuple(rewards),
                    search=search, seed=int(spec.get("seed", 0)))


# Bumped whenever the measurement changes what a stored result would hold.
CRITIC_RANKING_VERSION = 1
CRITIC_RANKING_FIELDS = ("kind", "title", "experiment", "overrides", "steps", "trials", "actions")
ANALYSED_PROFILE = "full"  # the profile whose trials an analysis of an experiment reruns


@dataclasses.dataclass(frozen=True)
class CriticRanking(Declared):
    """One resolved critic_ranking analysis."""

    command_verb = "analyse"

    name: str
    title: str
    experiment: Any   # ddpg.experiments.registry.Experiment, its run cut to `steps` and `trials`
                      # (and its agent changed by the spec's `overrides`, if any)
    steps: int
    trials: tuple[int, ...]
    actions: int      # grid points over [-1, 1], odd so that rest (a = 0) is one

    def config_dict(self) -> dict:
        return {"analysis": self.name, "kind": "critic_ranking", "version": CRITIC_RANKING_VERSION,
                "experiment": self.experiment.config_dict(), "actions": self.actions}


    @property
    def grid(self) -> np.ndarray:
        return np.linspace(-1.0, 1.0, self.actions, dtype=np.float32)


def _resolve_experiment_analysis(spec: dict, fields: tuple[str, ...], required: tuple[str, ...],
                                 registry, error, purpose: str):
    """What every analysis of an experiment's trials checks first: its fields, the named
    DDPG experiment (resolved in `ANALYSED_PROFILE`), and its list of trials. Returns the
    experiment and the trials; `purpose` says why it must be a DDPG experiment."""
    for key in spec:
        if key not in fields:
            raise error(key, f"unknown field; allowed: {', '.join(fields)}")
    for key in required:
        if key not in spec:
            raise error(key, "missing")
    if spec["experiment"] not in registry.experiments:
        raise error("experiment", f"unknown {spec['experiment']!r}; allowed: "
                                  f"{', '.join(registry.names)}")
    experiment = registry.resolve(spec["experiment"], ANALYSED_PROFILE)
    if not isinstance(experiment.agent, DDPGConfig):
        raise error("experiment", f"must be a DDPG experiment ({purpose}), got "
                                  f"{experiment.algorithm} for {spec['experiment']!r}")
    trials, seeds = spec["trials"], experiment.run.seeds
    if (not isinstance(trials, list) or not trials or len(set(trials)) != len(trials)
            or not all(isinstance(t, int) and not isinstance(t, bool) and t in seeds
                       for t in trials)):
        raise error("trials", f"must be a list of distinct trials of the {ANALYSED_PROFILE} "
                              f"profile (0-{max(seeds)}), got {trials!r}")
    return experiment, tuple(trials)


def _overridden_agent(agent: DDPGConfig, overrides, error, field: str, label: str = ""):
    """`agent` with `overrides` (a mapping of its fields to values) applied; an error names
    `field` (and `label`, the entry of it) and what is allowed."""
    where = f"{label}: " if label else ""
    allowed = [f.name for f in dataclasses.fields(DDPGConfig)]
    if not isinstance(overrides, dict):
        raise error(field, f"{where}must map fields of the agent to values, got {overrides!r}")
    for key in overrides:
        if key not in allowed:
            raise error(field, f"{where}unknown agent field {key!r}; allowed: {', '.join(allowed)}")
    try:
        return dataclasses.replace(agent, **overrides)
    except (TypeError, ValueError) as failure:
        raise error(field, f"{where}{failure}") from None


def resolve_critic_ranking(name: str, spec: dict, where: str, registry) -> CriticRanking:
    """Validate one ``critic_ranking`` entry of ``analyses``; errors name the field."""
    def error(field, message):
        return ValueError(f"{where}: analysis {name!r}: {field}: {message}")

    experiment, trials = _resolve_experiment_analysis(
        spec, CRITIC_RANKING_FIELDS, ("experiment", "steps", "trials", "actions"), registry,
        error, "a critic to ask")
    steps, actions = spec["steps"], spec["actions"]
    run = experiment.run
    if (not isinstance(steps, int) or isinstance(steps, bool) or steps < run.eval_every
            or steps % run.eval_every or steps > run.total_steps):
        raise error("steps", f"must be a multiple of the experiment's eval_every "
                             f"({run.eval_every}) up to its budget ({run.total_steps}), "
                             f"got {steps!r}")
    if not isinstance(actions, int) or isinstance(actions, bool) or actions < 3 or actions % 2 == 0:
        raise error("actions", f"must be an odd integer >= 3 (the grid holds a = 0), got {actions!r}")
    agent = _overridden_agent(experiment.agent, spec.get("overrides") or {}, error, "overrides")
    cut = dataclasses.replace(experiment, agent=agent,
                              run=dataclasses.replace(run, total_steps=steps, seeds=tuple(trials)))
    return CriticRanking(name=name, title=str(spec.get("title", name)), experiment=cut,
                         steps=steps, trials=tuple(trials), actions=actions)


EXPLORATION_REACH_VERSION = 1  # bumped when a stored result would hold other numbers
EXPLORATION_REACH_FIELDS = ("kind", "title", "experiment", "trials", "episodes", "explorations")
OWN_EXPLORATION = "own"  # the experiment's own warm-up, always measured, whole


@dataclasses.dataclass(frozen=True)
class ExplorationReach(Declared):
    """One resolved exploration_reach analysis."""

    command_verb = "analyse"

    name: str
    title: str
    experiment: Any   # ddpg.experiments.registry.Experiment (full profile): agent, task, seeds
    trials: tuple[int, ...]
    episodes: int     # per trial, for each other exploration
    explorations: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...]  # name, agent overrides

    def config_dict(self) -> dict:
        return {"analysis": self.name, "kind": "exploration_reach",
                "version": EXPLORATION_REACH_VERSION,
                "experiment": self.experiment.config_dict(), "trials": list(self.trials),
                "episodes": self.episodes,
                "explorations": [{"name": n, "overrides": dict(o)} for n, o in self.explorations]}

    @property
    def warmup_steps(self) -> int:
        return self.experiment.agent.warmup_steps

    @property
    def chunk_steps(self) -> int:
        """The steps of one compiled chunk: the experiment's evaluation period, as it ran."""
        return self.experiment.run.eval_every

    @property
    def names(self) -> tuple[str, ...]:
        """The explorations measured: the experiment's own first, then the declared."""
        return (OWN_EXPLORATION,) + tuple(n for n, _ in self.explorations)

    def agent(self, exploration: str):
        """The agent config that acts for `exploration`: the experiment's own, or that with
        the exploration's overrides and a warm-up at least as long as its episodes (no
        update happens while it is measured; a uniform warm-up acts uniformly throughout)."""
        base = self.experiment.agent
        if exploration == OWN_EXPLORATION:
            return base
        overrides = dict(dict(self.explorations)[exploration])
        steps = self.episodes * self.experiment.task.episode_length
        return dataclasses.replace(base, **overrides,
                                   warmup_steps=max(base.warmup_steps, steps))

    def steps(self, exploration: str) -> int:
        """Steps measured per trial: the whole warm-up of the experiment's own exploration
        (at least `episodes` episodes), `episodes` episodes of any other."""
        length = self.experiment.task.episode_length
        if exploration == OWN_EXPLORATION:
            return max(self.warmup_steps, self.episodes * length)
        return self.episodes * length


def resolve_exploration_reach(name: str, spec: dict, where: str, registry) -> ExplorationReach:
    """Validate one ``exploration_reach`` entry of ``analyses``; errors name the field."""
    def error(field, message):
        return ValueError(f"{where}: analysis {name!r}: {field}: {message}")

    experiment, trials = _resolve_experiment_analysis(
        spec, EXPLORATION_REACH_FIELDS, ("experiment", "trials", "episodes"), registry, error,
        "its warm-up explores with noise")
    params = dict(experiment.task.reward_params)
    if experiment.task.reward != "sparse" or params.get("shift", 0.0) != 0.0:
        raise error("experiment", "must train on the sparse reward without a shift (a step "
                                  f"is rewarded exactly where it is in the band), got "
                                  f"{experiment.task.reward!r} with {params}")
    if experiment.task.observation != "state":
        raise error("experiment", "must observe the thesis's state (the pole's angle is "
                                  f"read from it), got observation {experiment.task.observation!r}")
    episodes = spec["episodes"]
    if not isinstance(episodes, int) or isinstance(episodes, bool) or episodes < 1:
        raise error("episodes", f"must be a whole number >= 1, got {episodes!r}")
    declared = spec.get("explorations") or {}
    if not isinstance(declared, dict):
        raise error("explorations", f"must map names to agent overrides, got {declared!r}")
    explorations = []
    for label, overrides in declared.items():
        if label == OWN_EXPLORATION:
            raise error("explorations", f"{OWN_EXPLORATION!r} is the experiment's own, "
                                        "always measured; name the others")
        _overridden_agent(experiment.agent, overrides, error, "explorations", label)
        explorations.append((label, tuple(sorted(overrides.items()))))
    reach = ExplorationReach(name=name, title=str(spec.get("title", name)), experiment=experiment,
                             trials=tuple(trials), episodes=episodes,
                             explorations=tuple(explorations))
    for label in reach.names:
        if reach.steps(label) % reach.chunk_steps:
            raise error("episodes", f"{reach.steps(label)} steps of {label!r} are not whole "
                                    f"chunks of the experiment's {reach.chunk_steps} (eval_every)")
        capacity = reach.agent(label).memory_capacity
        if reach.steps(label) > capacity:
            raise error("episodes", f"{reach.steps(label)} steps of {label!r} overflow the "
                                    f"replay memory ({capacity}), where they are read from")
    return reach
