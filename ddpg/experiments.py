"""Declarative experiments: the registry in experiments.yaml, resolved per profile.

`run_or_load(name, profile)` is the only door from a chapter to the agents: it returns
the stored results when the hash of the resolved configuration matches, runs the
experiment when that fits the time allowed here, and otherwise stops with the command
to run and about how long it takes.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ddpg import config as config_lib
from ddpg.run_config import RunConfig
from tasks.config import TaskConfig

REPO_ROOT = Path(__file__).resolve().parent.parent
# Part of every config hash. Bump it with any change to the code that changes what a run
# produces (its numbers, not only its speed), so that results of older code are never
# loaded as current: `status` then lists them as stale. 2: the author's defaults
# (noise once per step, final layers, terminal time limit) and the control time step.
CODE_VERSION = 2
EXPERIMENT_FIELDS = ("figure", "title", "algorithm", "overrides", "task", "budget")
PROFILE_FIELDS = ("seeds", "steps", "eval_every", "eval_episodes")
TASK_FIELDS = tuple(f.name for f in dataclasses.fields(TaskConfig))


def experiments_path() -> Path:
    return Path(os.environ.get("DDPG_EXPERIMENTS", REPO_ROOT / "experiments.yaml"))


def config_hash(config: dict) -> str:
    """The key of a stored result: a hash of its resolved settings, canonically written."""
    canonical = json.dumps(config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class Experiment:
    """One resolved experiment: everything a run needs, and its hash."""

    name: str
    profile: str
    figure: str
    title: str
    algorithm: str
    agent: Any  # DDPGConfig or DQNConfig
    task: TaskConfig
    run: RunConfig

    def config_dict(self) -> dict:
        return {"experiment": self.name, "profile": self.profile, "code_version": CODE_VERSION,
                "algorithm": self.algorithm,
                "agent": config_lib.to_dict(self.agent), "task": self.task.to_dict(),
                "run": self.run.to_dict()}

    @property
    def config_hash(self) -> str:
        """Changes with any field of the resolved config (not with title or figure)."""
        return config_hash(self.config_dict())

    @property
    def command(self) -> str:
        return f"python -m ddpg run {self.name} --profile {self.profile}"


@dataclasses.dataclass(frozen=True)
class BridgePoint:
    """One experiment of a bridge: its end (``stock`` or ``thesis``) and the change made
    to that end (None for the end itself)."""

    side: str
    change: str | None
    experiment: str


class Registry:
    """The experiments and profiles of one YAML file, validated on load."""

    def __init__(self, path: Path | None = None):
        self.path = Path(path or experiments_path())
        try:
            raw = yaml.safe_load(self.path.read_text())
        except OSError as error:
            raise ValueError(f"{self.path}: cannot read the experiments file ({error})") from None
        except yaml.YAMLError as error:
            raise ValueError(f"{self.path}: not valid YAML ({error})") from None
        if (not isinstance(raw, dict) or not {"profiles", "experiments"} <= set(raw)
                or set(raw) - {"profiles", "experiments", "bridges", "analyses"}):
            raise ValueError(f"{self.path}: needs the top-level keys profiles and experiments "
                             "(and optionally bridges and analyses), nothing else")
        self.profiles: dict[str, dict] = raw["profiles"] or {}
        self.experiments: dict[str, dict] = dict(raw["experiments"] or {})
        self.analyses: dict[str, dict] = raw.get("analyses") or {}
        self.bridges: dict[str, list[BridgePoint]] = {}
        for name, spec in (raw.get("bridges") or {}).items():
            self.bridges[name] = self._expand_bridge(name, spec)
        for name, spec in self.profiles.items():
            self._check_profile(name, spec)
        for name in self.experiments:
            for profile in self.profiles:
                self.resolve(name, profile)  # every experiment resolves in every profile
        for name in self.analyses:
            self.resolve_analysis(name)

    def _error(self, where: str, message: str) -> ValueError:
        return ValueError(f"{self.path}: {where}: {message}")

    def _check_profile(self, name, spec):
        where = f"profile {name!r}"
        if not isinstance(spec, dict):
            raise self._error(where, "must be a mapping")
        for key in spec:
            if key not in PROFILE_FIELDS:
                raise self._error(where, f"unknown field {key!r}; allowed: {', '.join(PROFILE_FIELDS)}")
        for key in PROFILE_FIELDS:
            if key not in spec:
                raise self._error(where, f"missing field {key!r}")
        for key in ("seeds", "eval_every", "eval_episodes"):
            if not _is_int(spec[key]) or spec[key] < 1:
                raise self._error(f"{where}: {key}", f"must be an integer >= 1, got {spec[key]!r}")
        if spec["steps"] != "budget" and (not _is_int(spec["steps"]) or spec["steps"] < 1):
            raise self._error(f"{where}: steps",
                              f"must be an integer >= 1 or 'budget', got {spec['steps']!r}")

    @property
    def names(self) -> list[str]:
        return list(self.experiments)

    def _expand_bridge(self, name: str, spec) -> list["BridgePoint"]:
        """A bridge declares a stock experiment (one that learns), the changes that lead
        from it to Table 4.1, and a budget. It becomes experiments of its own: the stock
        end, the stock end with each change, the thesis end (every change) and the thesis
        end with each change undone (that field back at the stock end's value)."""
        where = f"bridge {name!r}"
        if not isinstance(spec, dict) or set(spec) - {"title", "stock", "budget", "changes"}:
            raise self._error(where, "needs stock, budget and changes (and optionally title)")
        stock_name = spec.get("stock")
        if stock_name not in self.experiments:
            raise self._error(f"{where}: stock", f"unknown experiment {stock_name!r}; allowed: "
                                                 f"{', '.join(self.experiments)}")
        stock = self.experiments[stock_name]
        changes = spec.get("changes") or {}
        if not isinstance(changes, dict) or not changes:
            raise self._error(f"{where}: changes", "must map each change's name to its "
                                                   "overrides and/or task fields")
        cls = config_lib.config_class(stock["algorithm"])
        defaults_agent = config_lib.to_dict(cls())
        defaults_task = TaskConfig().to_dict()
        stock_over, stock_task = dict(stock.get("overrides") or {}), dict(stock.get("task") or {})
        thesis_over, thesis_task = dict(stock_over), dict(stock_task)
        for change, fields in changes.items():
            if not isinstance(fields, dict) or not fields or set(fields) - {"overrides", "task"}:
                raise self._error(f"{where}: changes: {change}", "needs overrides and/or task")
            thesis_over.update(fields.get("overrides") or {})
            thesis_task.update(fields.get("task") or {})

        def entry(label, overrides, task):
            return {"figure": f"bridge {name}", "title": label, "algorithm": stock["algorithm"],
                    "overrides": overrides, "task": task, "budget": spec.get("budget")}

        points = [BridgePoint("stock", None, f"{name}_stock"),
                  BridgePoint("thesis", None, f"{name}_thesis")]
        self.experiments[points[0].experiment] = entry(f"{stock_name} (stock end)", stock_over, stock_task)
        self.experiments[points[1].experiment] = entry("Table 4.1 end", thesis_over, thesis_task)
        for change, fields in changes.items():
            over, task = fields.get("overrides") or {}, fields.get("task") or {}
            forward = BridgePoint("stock", change, f"{name}_stock+{change}")
            self.experiments[forward.experiment] = entry(
                f"stock end + {change}", {**stock_over, **over}, {**stock_task, **task})
            undone_over = {k: stock_over.get(k, defaults_agent.get(k)) for k in over}
            undone_task = {k: stock_task.get(k, defaults_task.get(k)) for k in task}
            reverse = BridgePoint("thesis", change, f"{name}_thesis-{change}")
            self.experiments[reverse.experiment] = entry(
                f"Table 4.1 end - {change}", {**thesis_over, **undone_over},
                {**thesis_task, **undone_task})
            points += [forward, reverse]
        return points

    def resolve_analysis(self, name: str):
        """The declared analysis `name` (see `ddpg.analysis`), validated."""
        from ddpg import analysis

        if name not in self.analyses:
            raise ValueError(f"{self.path}: unknown analysis {name!r}; allowed: "
                             f"{', '.join(self.analyses) or '(none declared)'}")
        return analysis.resolve(name, self.analyses[name], str(self.path))

    def resolve(self, name: str, profile: str) -> Experiment:
        if name not in self.experiments:
            raise ValueError(f"{self.path}: unknown experiment {name!r}; allowed: "
                             f"{', '.join(self.experiments)}")
        if profile not in self.profiles:
            raise ValueError(f"{self.path}: unknown profile {profile!r}; allowed: "
                             f"{', '.join(self.profiles)}")
        spec = self.experiments[name]
        where = f"experiment {name!r}"
        if not isinstance(spec, dict):
            raise self._error(where, "must be a mapping")
        for key in spec:
            if key not in EXPERIMENT_FIELDS:
                raise self._error(where, f"unknown field {key!r}; allowed: "
                                         f"{', '.join(EXPERIMENT_FIELDS)}")
        for key in ("figure", "algorithm", "budget"):
            if key not in spec:
                raise self._error(where, f"missing field {key!r}")
        if not _is_int(spec["budget"]) or spec["budget"] < 1:
            raise self._error(f"{where}: budget", f"must be an integer >= 1, got {spec['budget']!r}")
        try:
            cls = config_lib.config_class(spec["algorithm"])
        except ValueError as error:
            raise self._error(where, str(error)) from None
        overrides = spec.get("overrides") or {}
        if not isinstance(overrides, dict):
            raise self._error(f"{where}: overrides", "must be a mapping of config fields")
        try:
            agent = config_lib.with_overrides(cls(), _reject_quoted_values(cls, overrides))
        except ValueError as error:
            raise self._error(f"{where}: overrides", str(error)) from None
        task_spec = spec.get("task") or {}
        if not isinstance(task_spec, dict):
            raise self._error(f"{where}: task", "must be a mapping")
        for key in task_spec:
            if key not in TASK_FIELDS:
                raise self._error(f"{where}: task", f"unknown field {key!r}; allowed: "
                                                    f"{', '.join(TASK_FIELDS)}")
        try:
            task = TaskConfig(**task_spec)
        except (ValueError, TypeError) as error:
            raise self._error(f"{where}: task", str(error)) from None
        prof = self.profiles[profile]
        steps = spec["budget"] if prof["steps"] == "budget" else prof["steps"]
        run = RunConfig(total_steps=steps, seeds=tuple(range(prof["seeds"])),
                        eval_every=prof["eval_every"], eval_episodes=prof["eval_episodes"],
                        backend="mjx")
        try:
            run.validate(task.episode_length)
        except ValueError as error:
            raise self._error(f"{where} in profile {profile!r}", str(error)) from None
        return Experiment(name=name, profile=profile, figure=str(spec["figure"]),
                          title=str(spec.get("title", name)), algorithm=spec["algorithm"],
                          agent=agent, task=task, run=run)


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _reject_quoted_values(cls, overrides: dict) -> dict:
    """YAML values arrive typed: a quoted value for a non-string field is a wrong type,
    not something to parse (the command line's `--set` parses strings instead)."""
    kinds = {f.name: f.type for f in dataclasses.fields(cls)}  # annotations as strings
    for key, value in overrides.items():
        if key in kinds and isinstance(value, str) and kinds[key] != "str":
            raise ValueError(f"{key}: must be of type {kinds[key]}, got the string {value!r}")
    return overrides


def load_registry(path: Path | None = None) -> Registry:
    return Registry(path)


# --- results --------------------------------------------------------------------------

@dataclasses.dataclass
class ExperimentResult:
    experiment: Experiment
    metrics: dict[str, np.ndarray]
    manifest: dict
    folder: Path

    @property
    def eval_steps(self) -> np.ndarray:
        return self.metrics["eval_steps"]

    @property
    def test_returns(self) -> np.ndarray:
        """(trials, evaluations, episodes)."""
        return self.metrics["test_returns"]

    @property
    def test_trajectories(self) -> np.ndarray:
        return self.metrics["test_trajectories"]

    @property
    def train_returns(self) -> np.ndarray:
        return self.metrics["train_returns"]


class ExperimentNotRun(RuntimeError):
    """No stored result matches, and running it here would take too long."""


# Costs of the fast path when no benchmark has been recorded for this platform.
_COMPILE_S = 60.0
_WARMUP_STEP_S = 0.0004      # per seed
_LEARNING_STEP_S = 0.0025    # per seed, batch 32, 400-300 networks


def _recorded_learning_step_s(seeds: int) -> float | None:
    """Seconds per seed-step after the warm-up, from the throughput benchmark recorded for
    this platform (benchmarks/results/throughput_<platform>.json), if there is one."""
    import jax

    path = REPO_ROOT / "benchmarks" / "results" / f"throughput_{jax.default_backend()}.json"
    try:
        figures = json.loads(path.read_text())["figures_steps_per_s"]
    except (OSError, ValueError, KeyError):
        return None
    many = [v for k, v in figures.items() if k.startswith("fast_path_") and k.endswith("_seeds")]
    rate = figures.get("fast_path_1_seed") if seeds == 1 or not many else max(many)
    return 1.0 / rate if rate else None


def estimate_seconds(experiment: Experiment) -> float:
    """About how long the experiment takes on the fast path here: compilation, the
    warm-up, and the learning steps at the recorded benchmark rate (or rough defaults)."""
    run, agent = experiment.run, experiment.agent
    warm = min(run.total_steps, agent.warmup_steps)
    learn = run.total_steps - warm
    seeds = len(run.seeds)
    learning_step_s = _recorded_learning_step_s(seeds) or _LEARNING_STEP_S
    batch_factor = max(1.0, agent.batch_size / 32)
    return _COMPILE_S + seeds * (warm * _WARMUP_STEP_S + learn * learning_step_s * batch_factor)


def max_run_seconds() -> float:
    return 60.0 * float(os.environ.get("DDPG_MAX_RUN_MINUTES", "15"))


def format_duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} seconds"
    if seconds < 7200:
        return f"{seconds / 60:.0f} minutes"
    return f"{seconds / 3600:.1f} hours"


def run_or_load(name: str, profile: str, registry: Registry | None = None,
                max_seconds: float | None = None, show_progress: bool = True) -> ExperimentResult:
    """Stored results when their config hash matches; else run (within the time bound)."""
    from ddpg import store

    registry = registry or load_registry()
    experiment = registry.resolve(name, profile)
    stored = store.load(experiment)
    if stored is not None:
        return stored
    bound = max_run_seconds() if max_seconds is None else max_seconds
    estimate = estimate_seconds(experiment)
    if estimate > bound:
        raise ExperimentNotRun(
            f"experiment {name!r} (profile {profile!r}) has no stored result for its config "
            f"(hash {experiment.config_hash}); running it here would take about "
            f"{format_duration(estimate)}, more than the {format_duration(bound)} allowed "
            f"(DDPG_MAX_RUN_MINUTES). Run it first: {experiment.command}")
    return store.run_experiment(experiment, show_progress=show_progress)


def load_analysis(name: str, registry: Registry | None = None) -> dict:
    """The stored result of a declared analysis (it is never run from here: it takes
    tens of minutes); raises ExperimentNotRun with the command when none matches."""
    from ddpg import analysis

    spec = (registry or load_registry()).resolve_analysis(name)
    stored = analysis.load(spec)
    if stored is None:
        raise ExperimentNotRun(f"analysis {name!r} has no stored result for its settings "
                               f"(hash {spec.config_hash}); run it first: {spec.command}")
    return stored


class Policy:
    """A trained trial's deterministic policy: `policy(obs) -> action` in [-1, 1]."""

    def __init__(self, experiment: Experiment, trial: int, agent, state):
        from ddpg.host_loop import greedy_action

        self.experiment, self.trial, self.agent, self.state = experiment, trial, agent, state
        self._act = greedy_action(agent)

    def __call__(self, obs):
        return np.asarray(self._act(self.state, np.asarray(obs, np.float32)))

    def evaluate(self, episodes: int = 2, seed: int = 0, task: TaskConfig | None = None):
        """Returns and the first trajectory (a, s0, s1/pi) on the dm_control task."""
        from ddpg.host_loop import evaluate_dm

        return evaluate_dm(self.agent, self.state, task or self.experiment.task, episodes, seed,
                           greedy=self._act)


def load_policy(name: str, profile: str, trial: int = 0, registry: Registry | None = None) -> Policy:
    """The final policy of one trial of a stored experiment, ready to act and be evaluated."""
    import jax

    from ddpg import outputs, store
    from ddpg.train import make_agent

    registry = registry or load_registry()
    experiment = registry.resolve(name, profile)
    stored = store.load(experiment)
    if stored is None:
        raise ExperimentNotRun(f"experiment {name!r} (profile {profile!r}) has no stored result "
                               f"for its config; run it first: {experiment.command}")
    trials = len(experiment.run.seeds)
    if not 0 <= trial < trials:
        raise ValueError(f"trial: must be 0 to {trials - 1} for {name!r} ({profile}), got {trial!r}")
    agent = make_agent(experiment.agent, experiment.task)
    template = agent.init(jax.random.PRNGKey(0))
    with np.load(stored.folder / "final_params.npz") as arrays:
        state = outputs.restore_params(template, {k: arrays[k] for k in arrays.files}, trial)
    return Policy(experiment, trial, agent, state)
