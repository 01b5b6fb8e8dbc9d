"""The results store: results/<profile>/<experiment>/, written atomically, checksummed,
built from trial groups.

A stored result is a folder holding ``config.json``, ``metrics.npz``, ``final_params.npz``
(the acting network of every stored trial) and ``manifest.json``. The manifest says
which trials the folder holds (``trials``), which run produced each of them (``groups``:
commit, device, time), and the SHA-256 and size of every other file (``files``); loading
checks them, so a damaged, truncated, edited or missing file is named, never read as good.

A result may hold only some of its experiment's trials: groups run at different times
(``python -m ddpg run NAME --trials 0-4``) are merged into one folder, each trial's run
being bit-identical whatever its company. Work in progress lives beside the results in
``results/<profile>/.work/<experiment>/`` (checkpoints, status, job records, locks), and
nothing there is ever read as a result.
"""
from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from ddpg.experiments import manifest as manifest_lib
from ddpg.experiments.registry import Experiment, REPO_ROOT
from ddpg.experiments.trials import file_lock, format_trials
from ddpg.hashing import file_sha256
from ddpg.training import outputs

MANIFEST = "manifest.json"
CONFIG = "config.json"
METRICS = "metrics.npz"
PARAMS = "final_params.npz"
# The per-trial arrays of metrics.npz all lead with the trial axis; these do not.
SHARED_METRICS = ("eval_steps", "trajectory_steps")
# Test trajectories are kept at this many evaluations spread evenly over training, the
# first and the last included (every 10th of a full run's 101): what the book draws (the
# trajectory figure's few points, the outcome at the end), at a tenth of the size of all.
# Returns are kept at every evaluation.
TRAJECTORY_EVALUATIONS = 11
# Stored at half precision: the test trajectories are most of a result's size, and their
# fields (action, cart position in metres, pole angle / pi) lie within +-3, where float16
# is exact to 2e-3, far finer than anything read from them (the upright band is 0.1).
HALF_PRECISION_METRICS = ("test_trajectories",)


def results_root() -> Path:
    return Path(os.environ.get("DDPG_RESULTS", REPO_ROOT / "results"))


def result_folder(profile: str, name: str) -> Path:
    return results_root() / profile / name


def work_folder(profile: str, name: str, trials: tuple[int, ...] | None = None) -> Path:
    """Where a run keeps its checkpoint and status: one folder per experiment for a run of
    all its trials, and a subfolder per group of trials."""
    folder = results_root() / profile / ".work" / name
    return folder if trials is None else folder / f"trials-{format_trials(trials)}"


def locks_folder(experiment: Experiment) -> Path:
    """Where the trial locks of an experiment's runs are (`ddpg.experiments.trials`)."""
    return work_folder(experiment.profile, experiment.name) / "locks"


def run_folder(experiment: Experiment, trials) -> Path:
    """Where a run of these trials keeps its checkpoint, status and job record: the
    experiment's work folder for all its trials, its group's subfolder otherwise."""
    whole = tuple(trials) == tuple(experiment.run.seeds)
    return work_folder(experiment.profile, experiment.name, None if whole else tuple(trials))


def write_json_atomic(path: Path, data: dict) -> None:
    outputs.write_file_atomic(path, lambda f: json.dump(data, f, indent=2, sort_keys=True))


def read_json(path: Path) -> dict | None:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


# --- trials ---------------------------------------------------------------------------


# --- the result ---------------------------------------------------------------------------

@dataclasses.dataclass
class ExperimentResult:
    """A stored result: its arrays lead with the stored trials, in `trials` order.

    `fallback_from` and `fallback_reason` are set by `ddpg.experiments.loading.run_or_load` when
    this result is another profile's, shown in place of the one asked for."""

    experiment: Experiment
    metrics: dict[str, np.ndarray]
    manifest: dict
    folder: Path | None
    fallback_from: str | None = None
    fallback_reason: str | None = None

    @property
    def trials(self) -> tuple[int, ...]:
        """The trial numbers (seeds) stored, in the order of the arrays' first axis."""
        if "trials" in self.manifest:
            return tuple(self.manifest["trials"])
        return tuple(range(len(self.test_returns)))

    @property
    def groups(self) -> list[dict]:
        """The runs that produced the trials, one dict each (trials, command, commit,
        packages, device, times, peak memory), in trial order."""
        return self.manifest.get("groups") or [_legacy_group(self.manifest, self.trials)]

    def processors(self, trials) -> set[str | None]:
        """The processors (`manifest.processor_model`) of the groups that produced the named trials:
        runs from one seed agree to the bit only on one model."""
        wanted = set(trials)
        return {manifest_lib.processor_model(g.get("device")) for g in self.groups
                if wanted & set(g["trials"])}

    @property
    def wall_time_s(self) -> float:
        """The training time of all its groups together."""
        return round(sum(g.get("wall_time_s") or 0.0 for g in self.groups), 2)

    @property
    def trials_declared(self) -> int:
        return len(self.experiment.run.seeds)

    @property
    def complete(self) -> bool:
        """Whether every trial the profile declares is stored (else the result is partial
        and every verdict drawn from it provisional)."""
        return set(self.trials) >= set(self.experiment.run.seeds)

    @property
    def eval_steps(self) -> np.ndarray:
        return self.metrics["eval_steps"]

    @property
    def test_returns(self) -> np.ndarray:
        """(trials, evaluations, episodes)."""
        return self.metrics["test_returns"]

    @property
    def test_trajectories(self) -> np.ndarray:
        """(trials, kept evaluations, steps, 3): at `trajectory_steps`, the last included."""
        return self.metrics["test_trajectories"]

    @property
    def trajectory_steps(self) -> np.ndarray:
        """The evaluations whose test trajectories are kept (all, in an older result)."""
        return self.metrics.get("trajectory_steps", self.eval_steps)

    @property
    def has_networks(self) -> bool:
        """Whether the final networks are stored (see the profile's keep_networks)."""
        files = self.manifest.get("files")
        return files is None or PARAMS in files

    @property
    def train_returns(self) -> np.ndarray:
        return self.metrics["train_returns"]


class DamagedResult(RuntimeError):
    """A stored result of the current config that cannot be trusted: a file is missing,
    truncated or changed since it was written. The message names the file and the command
    that regenerates the result."""

    def __init__(self, folder: Path, file: str, reason: str, command: str | None = None):
        self.folder, self.file, self.reason, self.command = Path(folder), file, reason, command
        message = f"{self.folder / file}: {reason}; the result cannot be trusted"
        if command:
            message += f". Regenerate it (the damaged folder is replaced): {command}"
        super().__init__(message)

    @property
    def short(self) -> str:
        """For a caption or a status row: the file and what is wrong with it."""
        return f"{self.file}: {self.reason}"


# --- reading --------------------------------------------------------------------------

def verify(folder: Path, manifest: dict, command: str | None = None) -> None:
    """Raise DamagedResult unless every file the manifest lists is there with its size
    and SHA-256. A manifest of the older format, with no checksums, is checked by reading
    every array instead (the zip format's own CRCs catch a damaged member)."""
    folder = Path(folder)
    files = manifest.get("files")
    if files is None:
        for path in sorted(folder.glob("*.npz")):
            read_npz(folder, path.name, command)
        return
    for name, expected in sorted(files.items()):
        path = folder / name
        if not path.is_file():
            raise DamagedResult(folder, name, "missing", command)
        size = path.stat().st_size
        if size != expected["bytes"]:
            raise DamagedResult(folder, name, f"{size} bytes, the manifest says "
                                              f"{expected['bytes']} (truncated or replaced)", command)
        if file_sha256(path) != expected["sha256"]:
            raise DamagedResult(folder, name, "its checksum differs from the manifest's "
                                              "(changed since it was written)", command)


def read_npz(folder: Path, name: str, command: str | None = None) -> dict[str, np.ndarray]:
    try:
        with np.load(folder / name, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise DamagedResult(folder, name, "missing", command) from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        raise DamagedResult(folder, name, f"unreadable ({type(error).__name__}: {error})",
                            command) from None


def _read_manifest(folder: Path, command: str | None) -> dict | None:
    """The manifest, None if the folder holds no result, DamagedResult if unreadable."""
    path = folder / MANIFEST
    if not folder.exists():
        return None
    if not path.exists():
        if any(folder.iterdir()):
            raise DamagedResult(folder, MANIFEST, "missing", command)
        return None
    manifest = read_json(path)
    if manifest is None:
        raise DamagedResult(folder, MANIFEST, "not valid JSON (truncated?)", command)
    if manifest.get("status") != "complete":
        raise DamagedResult(folder, MANIFEST, f"status {manifest.get('status')!r}, "
                                              "not 'complete'", command)
    return manifest


def _check_shapes(folder, metrics, manifest, command):
    trials = manifest.get("trials")
    n = len(trials) if trials is not None else None
    for key, value in metrics.items():
        if key in SHARED_METRICS:
            continue
        if n is None:
            n = len(value)
        if value.ndim == 0 or len(value) != n:
            raise DamagedResult(folder, METRICS, f"{key} holds {value.shape[:1]} trials, "
                                                 f"the manifest says {n}", command)


def load(experiment: Experiment) -> ExperimentResult | None:
    """The stored result of this exact config (all or some of its trials), or None when
    there is none or only a stale one (another config or code version). Raises
    DamagedResult when the result of this config is there but cannot be trusted."""
    folder = result_folder(experiment.profile, experiment.name)
    manifest = _read_manifest(folder, experiment.command)
    if manifest is None or manifest.get("config_hash") != experiment.config_hash:
        return None
    verify(folder, manifest, experiment.command)
    metrics = read_npz(folder, METRICS, experiment.command)
    _check_shapes(folder, metrics, manifest, experiment.command)
    return ExperimentResult(experiment, metrics, manifest, folder)


def read_params(result: ExperimentResult) -> dict[str, np.ndarray]:
    """The final networks of the stored trials, name -> (trials, ...) arrays."""
    if not result.has_networks:
        experiment = result.experiment
        why = ("the experiment declares native_score: its policies' scores are in its metrics"
               if experiment.native_score else f"profile {experiment.profile!r} has "
               "keep_networks: false in the experiments file")
        raise ValueError(f"{experiment.name} [{experiment.profile}]: the stored result keeps no "
                         f"network parameters ({why}), so no policy can be loaded from it; "
                         "run it in a profile that keeps them")
    return read_npz(result.folder, PARAMS, result.experiment.command)


@dataclasses.dataclass(frozen=True)
class Inspection:
    """What is stored for an experiment, for `status`: never raises."""

    state: str  # not run / stale / damaged / partial / done
    result: ExperimentResult | None = None
    problem: str | None = None


def inspect(experiment: Experiment) -> Inspection:
    folder = result_folder(experiment.profile, experiment.name)
    try:
        stored = load(experiment)
    except DamagedResult as damage:
        return Inspection("damaged", problem=damage.short)
    if stored is not None:
        return Inspection("done" if stored.complete else "partial", stored)
    manifest = read_json(folder / MANIFEST)
    return Inspection("stale" if manifest and manifest.get("status") == "complete" else "not run")


# --- writing --------------------------------------------------------------------------

def group_info(experiment: Experiment, trials, started: str, wall_time_s: float,
               resumed_from_step: int = 0, command: str | None = None) -> dict:
    """Which run produced a group of trials (`ddpg.experiments.manifest.run_record`)."""
    return {"trials": list(trials), **manifest_lib.run_record(
        command or experiment.command, started, wall_time_s, resumed_from_step=resumed_from_step)}


def check_writable(profile: str) -> Path:
    """Refuse, before any training, a results folder that cannot be written."""
    folder = results_root() / profile
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as error:
        raise ValueError(f"results folder {folder}: cannot be written ({error.strerror or error}); "
                         "fix its permissions or set DDPG_RESULTS to a writable folder") from None
    return folder


def write_trials(experiment: Experiment, trials, metrics: dict[str, np.ndarray],
                 params: dict[str, np.ndarray], group: dict, score=None) -> ExperimentResult:
    """Merge a group of trials (arrays leading with `trials`) into the stored result of
    this config and write it atomically; a stale result (older config) is replaced, a
    damaged one of this config refuses. Serialised by a lock, so that two groups ending
    at once both land. `score`: see `merge`."""
    return merge(experiment, [(tuple(trials), metrics, params, [group])], score)


def merge(experiment: Experiment, parts, score=None) -> ExperimentResult:
    """Merge parts [(trials, metrics, params, groups)] into the stored result of this
    config; no trial may come twice. A native_score experiment's parts (the stored one too)
    pass through `score` (`ddpg.experiments.scoring.with_native_scores`, which the store
    cannot import: it reaches the policies' code)."""
    folder = result_folder(experiment.profile, experiment.name)
    with file_lock(work_folder(experiment.profile, experiment.name) / "store.lock"):
        try:
            stored = load(experiment)
        except DamagedResult as damage:
            # Damaged since the run began: keep it aside rather than lose the new trials.
            print(f"{damage}; moved to {_move_aside(experiment)}", file=sys.stderr)
            stored = None
        if stored is not None:
            parts = [(stored.trials, stored.metrics,
                      read_params(stored) if stored.has_networks else {},
                      stored.groups)] + list(parts)
        trials = [t for part in parts for t in part[0]]
        twice = sorted({t for t in trials if trials.count(t) > 1})
        if twice:
            raise ValueError(f"{experiment.name} [{experiment.profile}]: trials "
                             f"{format_trials(twice)} would be stored twice; the stored result "
                             f"has {format_trials(stored.trials) if stored else 'none'}")
        if experiment.native_score:  # each part scored where it is not yet
            if score is None:
                raise ValueError(f"{experiment.name}: declares native_score; merging its groups "
                                 "takes score=ddpg.experiments.scoring.with_native_scores")
            parts = [score(experiment, part) for part in parts]
        order = np.argsort(trials, kind="stable")
        metrics = _concatenate([thin_trajectories(p[1]) for p in parts], order, SHARED_METRICS,
                               experiment, "metrics")
        if experiment.keep_networks and any(not p[2] for p in parts):
            raise ValueError(f"{experiment.name} [{experiment.profile}]: a group to merge keeps no "
                             "network parameters, and this profile keeps them (keep_networks); "
                             "rerun that group here")
        # Results written before only the acting network was kept also hold the critic:
        # keep what acts, so that old and new groups merge.
        params = _concatenate([{k: v for k, v in p[2].items()
                                if k.split("/")[0] in outputs.NETWORKS} for p in parts],
                              order, (), experiment, "final parameters") \
            if experiment.keep_networks else None
        groups = sorted((g for p in parts for g in p[3]), key=lambda g: min(g["trials"]))
        manifest = {"experiment": experiment.name, "profile": experiment.profile,
                    "figure": experiment.figure, "config_hash": experiment.config_hash,
                    "trials": sorted(trials), "trials_declared": len(experiment.run.seeds),
                    "groups": groups}
        writers = {
            CONFIG: lambda p: p.write_text(json.dumps(experiment.config_dict(), indent=2,
                                                      sort_keys=True)),
            METRICS: lambda p: np.savez_compressed(p, **_storage_dtypes(metrics))}
        if params is not None:
            writers[PARAMS] = lambda p: np.savez_compressed(p, **params)
        outputs.write_checksummed_folder(folder, writers, manifest)
    return load(experiment)


def rewrite(experiment: Experiment, score=None) -> ExperimentResult | None:
    """Write the stored result of this config again, in the current storage format (its
    trials, metrics and groups unchanged; trajectories thinned, networks dropped where the
    experiment keeps none, a native_score experiment's scores added by `score`: see
    `merge`). None when there is no result of this config."""
    if load(experiment) is None:
        return None
    return merge(experiment, [], score)


def trajectory_indices(evaluations: int) -> np.ndarray:
    """Which of a run's evaluations keep their test trajectories: `TRAJECTORY_EVALUATIONS`
    spread evenly, the first and the last always among them."""
    if evaluations < 1:
        raise ValueError(f"evaluations must be >= 1, got {evaluations}")
    points = min(evaluations, TRAJECTORY_EVALUATIONS)
    return np.unique(np.linspace(0, evaluations - 1, points).round().astype(int))


def thin_trajectories(metrics: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Keep the test trajectories at `trajectory_indices` only, recording their steps as
    ``trajectory_steps``; metrics already thinned are returned as they are."""
    if "trajectory_steps" in metrics or "test_trajectories" not in metrics:
        return metrics
    eval_steps = metrics["eval_steps"]
    trajectories = metrics["test_trajectories"]
    if trajectories.shape[1] != len(eval_steps):
        raise ValueError(f"test_trajectories hold {trajectories.shape[1]} evaluations, "
                         f"eval_steps {len(eval_steps)}")
    kept = trajectory_indices(len(eval_steps))
    return {**metrics, "test_trajectories": trajectories[:, kept],
            "trajectory_steps": eval_steps[kept]}


def load_setting_aside_damaged(experiment: Experiment) -> tuple[ExperimentResult | None, Path | None]:
    """The stored result of this config (None if there is none); a damaged one is moved
    out of the way first, so that a new run can store its own, and where it went is
    returned with None. Nothing is deleted."""
    try:
        return load(experiment), None
    except DamagedResult:
        return None, _move_aside(experiment)


def _move_aside(experiment: Experiment) -> Path:
    """Move the result folder into its work folder, where nothing is read as a result."""
    stamp = manifest_lib.now().replace(":", "")
    target = work_folder(experiment.profile, experiment.name) / f"damaged-{stamp}"
    target.parent.mkdir(parents=True, exist_ok=True)
    result_folder(experiment.profile, experiment.name).rename(target)
    return target


def _storage_dtypes(metrics: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: v.astype(np.float16) if k in HALF_PRECISION_METRICS else v
            for k, v in metrics.items()}


def _legacy_group(manifest: dict, trials) -> dict:
    """A result written before trial groups: one group, its run's fields."""
    keys = ("command", "git_commit", "packages", "device", "started", "finished",
            "wall_time_s", "peak_memory_gib", "resumed_from_step")
    return {"trials": list(trials), **{k: manifest.get(k) for k in keys}}


def _concatenate(dicts, order, shared, experiment, what):
    keys = set(dicts[0])
    for d in dicts[1:]:
        if set(d) != keys:
            raise ValueError(f"{experiment.name}: the groups' {what} hold different arrays "
                             f"({sorted(keys ^ set(d))}); they were not made by the same code")
    out = {}
    for key in sorted(keys):
        if key in shared:
            for d in dicts[1:]:
                if not np.array_equal(d[key], dicts[0][key]):
                    raise ValueError(f"{experiment.name}: the groups' {key} differ")
            out[key] = dicts[0][key]
        else:
            out[key] = np.concatenate([d[key] for d in dicts])[order]
    return out


def import_result(experiment: Experiment, folder: Path, score=None) -> ExperimentResult:
    """Merge a result produced elsewhere (another machine's results folder for this
    experiment) into this store; refused unless it is of exactly this config. `score`:
    see `merge`."""
    folder = Path(folder)
    manifest = _read_manifest(folder, None)
    if manifest is None:
        raise ValueError(f"{folder}: holds no result")
    if manifest.get("config_hash") != experiment.config_hash:
        raise ValueError(f"{folder}: a result of another config (hash "
                         f"{manifest.get('config_hash')}, the current config of "
                         f"{experiment.name} [{experiment.profile}] is {experiment.config_hash}); "
                         "it was made by other code or settings and is not merged")
    verify(folder, manifest)
    metrics = read_npz(folder, METRICS)
    _check_shapes(folder, metrics, manifest, None)
    files = manifest.get("files")
    params = read_npz(folder, PARAMS) if files is None or PARAMS in files else {}
    trials = tuple(manifest.get("trials") or range(len(metrics["test_returns"])))
    groups = manifest.get("groups") or [_legacy_group(manifest, trials)]
    return merge(experiment, [(trials, metrics, params, groups)], score)
