"""The registry: experiments.yaml's profiles, experiments, bridges and analyses, validated
on load and resolved into `Experiment`s (every setting a run needs, and its hash).

Nothing here runs or stores anything: `ddpg.experiments.runner` runs an experiment, `ddpg.experiments.store`
keeps its result, and `ddpg.experiments.loading` is the door the book uses.
"""
from __future__ import annotations

import copy
import dataclasses
import os
from pathlib import Path
from typing import Any, NamedTuple

import yaml

from ddpg.agents import config as config_lib
from ddpg.experiments import analyses as analysis
from ddpg.hashing import Declared
from ddpg.training.run_config import RunConfig
from tasks.config import TaskConfig

# Part of every config hash. Bump it with any change to the code that changes what a run
# produces (its numbers, not only its speed), so that results of older code are never
# loaded as current: `status` then lists them as stale. 2: the author's defaults
# (noise once per step, final layers, terminal time limit) and the control time step.
CODE_VERSION = 2
EXPERIMENT_FIELDS = ("figure", "title", "algorithm", "overrides", "task", "budget", "native_score")
PROFILE_FIELDS = ("seeds", "steps", "eval_every", "eval_episodes")
# Optional, and not part of any config hash: they change what is stored, not what is run.
PROFILE_STORAGE_FIELDS = ("keep_networks",)
# Optional: `literal: true` resolves the experiments as declared, without the `setting`.
# The pilot curves measure Table 4.1 on candidate task settings, so what they measured
# must not move once a choice is recorded (a candidate may also be a figure's experiment).
PROFILE_SETTING_FIELDS = ("literal",)
TASK_FIELDS = tuple(f.name for f in dataclasses.fields(TaskConfig))
# Where the repository is: experiments.yaml, results/ and benchmarks/ sit at its root.
REPO_ROOT = Path(__file__).resolve().parents[2]


def experiments_path() -> Path:
    return Path(os.environ.get("DDPG_EXPERIMENTS", REPO_ROOT / "experiments.yaml"))


@dataclasses.dataclass(frozen=True)
class Experiment(Declared):
    """One resolved experiment: everything a run needs, and its hash."""

    name: str
    profile: str
    figure: str
    title: str
    algorithm: str
    agent: Any  # DDPGConfig or DQNConfig
    task: TaskConfig
    run: RunConfig
    # Whether the stored result keeps the final networks (what load_policy needs); the
    # profile's `keep_networks`. Storage only: not in the hash.
    keep_networks: bool = True
    # Whether each group's final policies are scored on dm_control's cartpole.swingup as
    # it is stored, the scores kept in its metrics and its networks not kept (the
    # experiment's `native_score`: `ddpg.experiments.scoring`). Storage only: not in the hash.
    native_score: bool = False

    def config_dict(self) -> dict:
        return {"experiment": self.name, "profile": self.profile, "code_version": CODE_VERSION,
                "algorithm": self.algorithm,
                "agent": config_lib.to_dict(self.agent), "task": self.task.to_dict(),
                "run": self.run.to_dict()}

    @property
    def command_options(self) -> str:
        return f" --profile {self.profile}"


@dataclasses.dataclass(frozen=True)
class BridgePoint:
    """One experiment of a bridge: its end (``stock`` or ``thesis``) and the change made
    to that end (None for the end itself; "A & B" for a declared pair undone together)."""

    side: str
    change: str | None
    experiment: str

    @property
    def is_pair(self) -> bool:
        return self.change is not None and PAIR_JOIN in self.change


PAIR_JOIN = " & "


# libyaml's safe loader where PyYAML was built with it (the same documents, about ten
# times faster: the file is read by every chapter and most tests).
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class DuplicateKey(ValueError):
    """A mapping of experiments.yaml names one key twice (PyYAML would keep the last)."""


class _UniqueKeyLoader(_SAFE_LOADER):
    """The safe loader, refusing a key that a mapping names twice: two experiments of one
    name would otherwise load without a word, the later one replacing the first."""


def _construct_unique_mapping(loader, node, deep=False):
    seen: dict = {}
    for key_node, _ in node.value:  # the mapping's own keys: a merge (<<) may be overridden
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue
        key = loader.construct_object(key_node, deep=True)
        line = key_node.start_mark.line + 1
        if key in seen:
            raise DuplicateKey(f"duplicate key {key!r} on lines {seen[key]} and {line}: "
                               "each name may be declared once")
        seen[key] = line
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                 _construct_unique_mapping)


class Setting(NamedTuple):
    """The task setting of the thesis's experiments, as experiments.yaml declares it: the
    pilot experiment it comes from, why, and the experiments built on it."""
    pilot: str
    reason: str
    experiments: tuple[str, ...]
    # The budgets are read off the pilot's first `budget_trials` trials (None: all stored).
    # A budget is part of every config it sets: read off a pilot that grows, it would move
    # with each trial added, and each move would make every full result another config.
    budget_trials: int | None = None


class BookSuites(NamedTuple):
    """What the book reads, as experiments.yaml's ``book`` section declares it: the library
    needs it (``status --book``, `plan`'s order) and must not import the book to know it."""
    profile: str = "full"                # the default of $DDPG_BOOK_PROFILE
    fallback: str = "smoke"              # shown, and said so, where a result is missing
    evaluation: tuple[str, ...] = ()     # the evaluation chapter's experiments
    remedies: tuple[str, ...] = ()       # of those, the ones that test why a figure failed
    pending: tuple[str, ...] = ()        # declared for the evaluation, not yet shown in it
    pilots: tuple[str, ...] = ()         # the fidelity chapter's pilots (pilot profile)
    deviation_pilots: tuple[str, ...] = ()  # the pilots of the chosen deviation


BOOK_FIELDS = BookSuites._fields
TOP_LEVEL = ("profiles", "experiments", "bridges", "analyses", "setting", "book")


class Registry:
    """The experiments and profiles of one YAML file, validated on load."""

    def __init__(self, path: Path | None = None):
        self.path = Path(path or experiments_path())
        try:
            raw = yaml.load(self.path.read_text(), Loader=_UniqueKeyLoader)
        except DuplicateKey as error:
            raise ValueError(f"{self.path}: {error}") from None
        except OSError as error:
            raise ValueError(f"{self.path}: cannot read the experiments file ({error})") from None
        except yaml.YAMLError as error:
            raise ValueError(f"{self.path}: not valid YAML ({error})") from None
        if (not isinstance(raw, dict) or not {"profiles", "experiments"} <= set(raw)
                or set(raw) - set(TOP_LEVEL)):
            raise ValueError(f"{self.path}: needs the top-level keys profiles and experiments "
                             "(and optionally bridges, analyses, setting and book), nothing else")
        self.profiles: dict[str, dict] = raw["profiles"] or {}
        self.experiments: dict[str, dict] = dict(raw["experiments"] or {})
        # As declared: what a literal profile resolves (`_apply_setting` rewrites the others).
        self.declared: dict[str, dict] = dict(self.experiments)
        self.setting: Setting | None = None
        if raw.get("setting") is not None:
            self.setting = self._apply_setting(raw["setting"])
        self.analyses: dict[str, dict] = raw.get("analyses") or {}
        self.bridges: dict[str, list[BridgePoint]] = {}
        for name, spec in (raw.get("bridges") or {}).items():
            self.bridges[name] = self._expand_bridge(name, spec)
        for name, spec in self.experiments.items():  # a bridge's points are measured as declared
            self.declared.setdefault(name, spec)
        for name, spec in self.profiles.items():
            self._check_profile(name, spec)
        for name in self.experiments:
            for profile in self.profiles:
                self.resolve(name, profile)  # every experiment resolves in every profile
        for name in self.analyses:
            self.resolve_analysis(name)
        self.book = self._book_suites(raw.get("book"))

    def _book_suites(self, spec) -> BookSuites:
        where = "book"
        if spec is None:
            return BookSuites()
        if not isinstance(spec, dict):
            raise self._error(where, f"must be a mapping of {', '.join(BOOK_FIELDS)}")
        for key in spec:
            if key not in BOOK_FIELDS:
                raise self._error(where, f"unknown field {key!r}; allowed: {', '.join(BOOK_FIELDS)}")
        found = {}
        for key in ("profile", "fallback"):
            if key in spec:
                if spec[key] not in self.profiles:
                    raise self._error(f"{where}: {key}", f"unknown profile {spec[key]!r}; "
                                      f"allowed: {', '.join(self.profiles)}")
                found[key] = spec[key]
        for key in BOOK_FIELDS[2:]:
            names = spec.get(key) or []
            if not isinstance(names, list):
                raise self._error(f"{where}: {key}", "must be a list of experiments")
            unknown = [n for n in names if n not in self.experiments]
            if unknown:
                raise self._error(f"{where}: {key}", f"unknown experiment {unknown[0]!r}; "
                                  f"allowed: {', '.join(self.experiments)}")
            found[key] = tuple(names)
        stray = set(found.get("remedies", ())) - set(found.get("evaluation", ()))
        if stray:
            raise self._error(f"{where}: remedies", f"{sorted(stray)[0]!r} must be listed "
                                                    "in evaluation too")
        return BookSuites(**found)

    def _error(self, where: str, message: str) -> ValueError:
        return ValueError(f"{self.path}: {where}: {message}")

    def _check_profile(self, name, spec):
        where = f"profile {name!r}"
        if not isinstance(spec, dict):
            raise self._error(where, "must be a mapping")
        for key in spec:
            allowed = PROFILE_FIELDS + PROFILE_STORAGE_FIELDS + PROFILE_SETTING_FIELDS
            if key not in allowed:
                raise self._error(where, f"unknown field {key!r}; allowed: {', '.join(allowed)}")
        for key in PROFILE_FIELDS:
            if key not in spec:
                raise self._error(where, f"missing field {key!r}")
        for key in ("seeds", "eval_every", "eval_episodes"):
            if not _is_int(spec[key]) or spec[key] < 1:
                raise self._error(f"{where}: {key}", f"must be an integer >= 1, got {spec[key]!r}")
        for key in PROFILE_STORAGE_FIELDS + PROFILE_SETTING_FIELDS:
            if not isinstance(spec.get(key, False), bool):
                raise self._error(f"{where}: {key}", f"must be true or false, got {spec[key]!r}")
        if spec["steps"] != "budget" and (not _is_int(spec["steps"]) or spec["steps"] < 1):
            raise self._error(f"{where}: steps",
                              f"must be an integer >= 1 or 'budget', got {spec['steps']!r}")

    @property
    def names(self) -> list[str]:
        return list(self.experiments)

    def _apply_setting(self, spec) -> "Setting":
        """The task setting of the thesis's experiments: a pilot experiment whose task and
        agent overrides become the base of each listed experiment (whose own fields win;
        reward parameters merge where both name the same reward; an experiment of another
        algorithm takes the task alone)."""
        where = "setting"
        if (not isinstance(spec, dict) or not {"pilot", "reason", "experiments"} <= set(spec)
                or set(spec) - {"pilot", "reason", "experiments", "budget_trials"}):
            raise self._error(where, "needs pilot, reason and experiments (and optionally "
                                     "budget_trials), nothing else")
        budget_trials = spec.get("budget_trials")
        if budget_trials is not None and (isinstance(budget_trials, bool)
                                          or not isinstance(budget_trials, int)
                                          or budget_trials < 1):
            raise self._error(f"{where}: budget_trials",
                              f"must be a whole number >= 1, got {budget_trials!r}")
        pilot = spec["pilot"]
        if pilot not in self.experiments:
            raise self._error(f"{where}: pilot", f"unknown experiment {pilot!r}; allowed: "
                                                 f"{', '.join(self.experiments)}")
        if not isinstance(spec["reason"], str) or not spec["reason"].strip():
            raise self._error(f"{where}: reason", "must be a non-empty string")
        names = spec["experiments"]
        if not isinstance(names, list) or not names:
            raise self._error(f"{where}: experiments", "must be a non-empty list of experiments")
        base = self.experiments[pilot]
        if not isinstance(base, dict):
            raise self._error(f"experiment {pilot!r}", "must be a mapping")
        base_task, base_over = dict(base.get("task") or {}), dict(base.get("overrides") or {})
        default_reward = TaskConfig().reward
        for name in names:
            if name not in self.experiments or name == pilot:
                raise self._error(f"{where}: experiments", f"{name!r} is not a declared "
                                  f"experiment other than the pilot; allowed: "
                                  f"{', '.join(n for n in self.experiments if n != pilot)}")
            own = self.experiments[name]
            if not isinstance(own, dict):
                raise self._error(f"experiment {name!r}", "must be a mapping")
            task_own = dict(own.get("task") or {})
            task = {**base_task, **task_own}
            base_reward = base_task.get("reward", default_reward)
            if task_own.get("reward", base_reward) == base_reward:  # no reward of its own: the pilot's
                params = {**(base_task.get("reward_params") or {}),
                          **(task_own.get("reward_params") or {})}
            else:  # another reward: the pilot's parameters are not its own
                params = task_own.get("reward_params") or {}
            task.pop("reward_params", None)
            if params:
                task["reward_params"] = params
            # The pilot's agent fields are its algorithm's: another algorithm takes the task.
            same = own.get("algorithm") == base.get("algorithm")
            overrides = {**(base_over if same else {}), **(own.get("overrides") or {})}
            self.experiments[name] = {**own, "task": task, "overrides": overrides}
        return Setting(pilot, spec["reason"].strip(), tuple(names), budget_trials)

    def _expand_bridge(self, name: str, spec) -> list["BridgePoint"]:
        """A bridge declares a stock experiment (one that learns), the changes that lead
        from it to Table 4.1, and a budget. It becomes experiments of its own: the stock
        end, the stock end with each change, the thesis end (every change) and the thesis
        end with each change undone (that field back at the stock end's value)."""
        where = f"bridge {name!r}"
        if not isinstance(spec, dict) or set(spec) - {"title", "stock", "budget", "changes", "pairs"}:
            raise self._error(where, "needs stock, budget and changes (and optionally title "
                                     "and pairs)")
        stock_name = spec.get("stock")
        if stock_name not in self.experiments:
            raise self._error(f"{where}: stock", f"unknown experiment {stock_name!r}; allowed: "
                                                 f"{', '.join(self.experiments)}")
        stock = self.declared[stock_name]
        changes = spec.get("changes") or {}
        if not isinstance(changes, dict) or not changes:
            raise self._error(f"{where}: changes", "must map each change's name to its "
                                                   "overrides and/or task fields")
        cls = config_lib.config_class(stock["algorithm"])
        defaults_agent = config_lib.all_fields(cls())
        defaults_task = TaskConfig().to_dict()
        stock_over, stock_task = dict(stock.get("overrides") or {}), dict(stock.get("task") or {})
        thesis_over, thesis_task = dict(stock_over), dict(stock_task)
        for change, fields in changes.items():
            if not isinstance(fields, dict) or not fields or set(fields) - {"overrides", "task"}:
                raise self._error(f"{where}: changes: {change}", "needs overrides and/or task")
            thesis_over.update(fields.get("overrides") or {})
            thesis_task.update(fields.get("task") or {})

        def entry(label, overrides, task):
            return {"figure": "bridge" if name == "bridge" else f"bridge {name}", "title": label, "algorithm": stock["algorithm"],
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
        # Pairs of changes undone together at the Table 4.1 end: where one change matters
        # only in the company of another.
        pairs = spec.get("pairs") or []
        if not isinstance(pairs, list):
            raise self._error(f"{where}: pairs", "must be a list of [change, change]")
        for pair in pairs:
            if (not isinstance(pair, list) or len(pair) != 2 or pair[0] == pair[1]
                    or any(c not in changes for c in pair)):
                raise self._error(f"{where}: pairs", f"each pair must name two different "
                                  f"changes of {', '.join(changes)}; got {pair!r}")
            over, task = {}, {}
            for change in pair:
                over.update({k: stock_over.get(k, defaults_agent.get(k))
                             for k in changes[change].get("overrides") or {}})
                task.update({k: stock_task.get(k, defaults_task.get(k))
                             for k in changes[change].get("task") or {}})
            point = BridgePoint("thesis", PAIR_JOIN.join(pair), f"{name}_thesis-{pair[0]}-{pair[1]}")
            self.experiments[point.experiment] = entry(
                f"Table 4.1 end - {pair[0]} - {pair[1]}", {**thesis_over, **over},
                {**thesis_task, **task})
            points.append(point)
        return points

    def resolve_analysis(self, name: str):
        """The declared analysis `name` (see `ddpg.experiments.analyses`), validated."""
        if name not in self.analyses:
            raise ValueError(f"{self.path}: unknown analysis {name!r}; allowed: "
                             f"{', '.join(self.analyses) or '(none declared)'}")
        return analysis.resolve(name, self.analyses[name], str(self.path), self)

    def with_experiment(self, name: str, spec: dict, profiles: dict | None = None) -> "Registry":
        """A copy of this registry with one more experiment, in experiments.yaml's form
        (figure, title, algorithm, overrides, task, budget), and optionally more profiles
        ({name: {seeds, steps, eval_every, eval_episodes}}): each is checked, and fails, as
        the file's own are. The setting is not applied to it: the spec names every field
        it changes. Nothing is written to the file."""
        if not isinstance(spec, dict):
            raise self._error(f"experiment {name!r}", "must be a mapping")
        other = copy.copy(self)
        other.experiments = {**self.experiments, name: dict(spec)}
        other.declared = {**self.declared, name: dict(spec)}
        other.profiles = dict(self.profiles)
        for profile, profile_spec in (profiles or {}).items():
            other._check_profile(profile, profile_spec)
            other.profiles[profile] = profile_spec
        for profile in other.profiles:
            other.resolve(name, profile)
        return other

    def resolve(self, name: str, profile: str) -> Experiment:
        if name not in self.experiments:
            raise ValueError(f"{self.path}: unknown experiment {name!r}; allowed: "
                             f"{', '.join(self.experiments)}")
        if profile not in self.profiles:
            raise ValueError(f"{self.path}: unknown profile {profile!r}; allowed: "
                             f"{', '.join(self.profiles)}")
        literal = self.profiles[profile].get("literal", False)
        spec = (self.declared if literal else self.experiments)[name]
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
        native_score = spec.get("native_score", False)
        if not isinstance(native_score, bool):
            raise self._error(f"{where}: native_score", f"must be true or false, got {native_score!r}")
        return Experiment(name=name, profile=profile, figure=str(spec["figure"]),
                          title=str(spec.get("title", name)), algorithm=spec["algorithm"],
                          agent=agent, task=task, run=run,
                          keep_networks=prof.get("keep_networks", True) and not native_score,
                          native_score=native_score)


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

