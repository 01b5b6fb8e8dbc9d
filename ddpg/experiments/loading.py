"""The door from a chapter to the experiments: `run_or_load`, `load_stored`,
`load_policy`, `load_policies`, `swingup_scores` and `load_analysis`.

`results_at(folder)` points them all at a scratch store for a block (the playground's).

`run_or_load(name, profile)` returns the stored result when the hash of the resolved
configuration matches (all its trials, or the groups stored so far), runs the experiment
when that fits the time allowed here, and otherwise stops with the command to run and
about how long it takes. The registry (`ddpg.experiments.registry`), the runner (`ddpg.experiments.runner`) and
the store (`ddpg.experiments.store`) do the work; the book reaches results only through here.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from ddpg.experiments import analysis_run, runner, store, throughput
from ddpg.experiments.registry import REPO_ROOT, Registry, load_registry
from ddpg.experiments.scoring import (EPISODES, METRIC, Policy, policies_from,  # noqa: F401
                                      trial_scores)  # (Policy: the door's type)
from ddpg.experiments.store import DamagedResult, ExperimentResult
from ddpg.experiments.trials import format_trials


@contextlib.contextmanager
def results_at(folder):
    """Store and load results under `folder` instead, for the `with` block: a scratch store
    of the user's own runs (the playground's). Refuses the committed results folder, whose
    results each come from a declared experiment."""
    folder = Path(folder).resolve()
    committed = (REPO_ROOT / "results").resolve()
    if folder == committed or committed in folder.parents:
        raise ValueError(f"folder: a scratch store outside {committed}, got {folder}")
    before = os.environ.get("DDPG_RESULTS")
    os.environ["DDPG_RESULTS"] = str(folder)
    try:
        yield folder
    finally:
        if before is None:
            os.environ.pop("DDPG_RESULTS", None)
        else:
            os.environ["DDPG_RESULTS"] = before


class ExperimentNotRun(RuntimeError):
    """No stored result matches, and running it here would take too long."""


def load_stored(name: str, profile: str, registry: Registry | None = None) -> ExperimentResult | None:
    """The stored result of the experiment's current config (all or some of its trials),
    or None; never runs. Raises DamagedResult when that result cannot be trusted."""
    return store.load((registry or load_registry()).resolve(name, profile))


def run_or_load(name: str, profile: str, registry: Registry | None = None,
                max_seconds: float | None = None, show_progress: bool = True,
                fallback: str | None = None) -> ExperimentResult:
    """The stored result when its config hash matches (partial results included: see
    `ExperimentResult.complete`); else the run, when it fits the time bound.

    With a `fallback` profile, an experiment with no usable result in `profile` (none
    stored, or a damaged one) gives the fallback profile's instead, run here if need be,
    and the result says why (`fallback_from`, `fallback_reason`)."""
    registry = registry or load_registry()
    experiment = registry.resolve(name, profile)
    try:
        stored = store.load(experiment)
    except DamagedResult as damage:
        if fallback is None or fallback == profile:
            raise
        return _fallen_back(name, fallback, registry, max_seconds, show_progress, profile,
                            f"the stored '{profile}' result is damaged ({damage.short}); "
                            f"{experiment.command} regenerates it")
    if stored is not None:
        return stored
    if fallback is not None and fallback != profile:
        return _fallen_back(name, fallback, registry, max_seconds, show_progress, profile,
                            f"no '{profile}' result is stored yet; {experiment.command} "
                            "produces it")
    bound = throughput.max_run_seconds() if max_seconds is None else max_seconds
    estimate = throughput.estimate_seconds(experiment)
    if estimate > bound:
        raise ExperimentNotRun(
            f"experiment {name!r} (profile {profile!r}) has no stored result for its config "
            f"(hash {experiment.config_hash}); running it here would take about "
            f"{throughput.format_duration(estimate)}, more than the {throughput.format_duration(bound)} allowed "
            f"(DDPG_MAX_RUN_MINUTES). Run it first: {experiment.command}")
    return runner.run_experiment(experiment, show_progress=show_progress)


def _fallen_back(name, fallback, registry, max_seconds, show_progress, wanted, reason):
    result = run_or_load(name, fallback, registry, max_seconds, show_progress)
    result.fallback_from, result.fallback_reason = wanted, reason
    return result


def load_analysis(name: str, registry: Registry | None = None) -> dict:
    """The stored result of a declared analysis (it is never run from here: it takes
    tens of minutes); raises ExperimentNotRun with the command when none matches."""
    spec = (registry or load_registry()).resolve_analysis(name)
    stored = analysis_run.load(spec)
    if stored is None:
        raise ExperimentNotRun(f"analysis {name!r} has no stored result for its settings "
                               f"(hash {spec.config_hash}); run it first: {spec.command}")
    return stored


def load_policy(name: str, profile: str, trial: int = 0, registry: Registry | None = None) -> Policy:
    """The final policy of one stored trial of an experiment, ready to act and be evaluated."""
    return load_policies(name, profile, (trial,), registry)[trial]


def load_policies(name: str, profile: str, trials: tuple[int, ...] | None = None,
                  registry: Registry | None = None) -> dict[int, Policy]:
    """Trial -> final policy, for `trials` (every stored trial by default): the result is
    read and checked once, and the policies share one agent and one compiled action."""
    registry = registry or load_registry()
    experiment = registry.resolve(name, profile)
    stored = store.load(experiment)
    if stored is None:
        raise ExperimentNotRun(f"experiment {name!r} (profile {profile!r}) has no stored result "
                               f"for its config; run it first: {experiment.command}")
    trials = stored.trials if trials is None else tuple(trials)
    for trial in trials:
        if trial not in stored.trials:
            raise ValueError(f"trial: must be one of the stored trials "
                             f"{format_trials(stored.trials)} of {name!r} ({profile}), "
                             f"got {trial!r}")
    return policies_from(experiment, store.read_params(stored), stored.trials, trials)


def swingup_scores(name: str, profile: str, episodes: int = EPISODES,
                   registry: Registry | None = None) -> dict[int, np.ndarray]:
    """Trial -> its final policy's returns on dm_control's cartpole.swingup (`episodes`
    each, `ddpg.experiments.scoring`): read from the metrics where the run stored them (a
    native_score experiment), else scored here from the stored networks."""
    registry = registry or load_registry()
    stored = load_stored(name, profile, registry)
    if stored is not None and METRIC in stored.metrics:
        if episodes != EPISODES:
            raise ValueError(f"episodes: {name!r} ({profile}) stored its scores over "
                             f"{EPISODES} episodes per trial, not {episodes!r}")
        return dict(zip(stored.trials, np.asarray(stored.metrics[METRIC])))
    policies = load_policies(name, profile, registry=registry)
    return dict(zip(sorted(policies), trial_scores(policies, episodes)))
