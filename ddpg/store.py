"""The results store: results/<profile>/<experiment>/, written atomically, resumable.

A complete result is a folder written by `ddpg.outputs.write_run` (config, metrics,
final parameters, manifest with ``status: complete``) under the experiment's name.
Work in progress lives beside it in ``results/<profile>/.work/<experiment>/``: the
checkpoint (the whole training carry and history, saved at chunk boundaries), a
``status.json`` (state, progress, process) and, for submitted jobs, ``job.json``.
Nothing in ``.work`` is ever read as a result.
"""
from __future__ import annotations

import json
import os
import socket
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from ddpg import manifest as manifest_lib
from ddpg import outputs
from ddpg.experiments import REPO_ROOT, Experiment, ExperimentResult

CHECKPOINT_INTERVAL_S = float(os.environ.get("DDPG_CHECKPOINT_SECONDS", "60"))


def results_root() -> Path:
    return Path(os.environ.get("DDPG_RESULTS", REPO_ROOT / "results"))


def result_folder(profile: str, name: str) -> Path:
    return results_root() / profile / name


def work_folder(profile: str, name: str) -> Path:
    return results_root() / profile / ".work" / name


def write_json_atomic(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".tmp-", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2, sort_keys=True)
    os.replace(tmp, path)


def read_json(path: Path) -> dict | None:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def load(experiment: Experiment) -> ExperimentResult | None:
    """The stored result of this exact config, or None (missing, incomplete or stale)."""
    folder = result_folder(experiment.profile, experiment.name)
    if not outputs.is_complete(folder):
        return None
    manifest = read_json(folder / "manifest.json") or {}
    if manifest.get("config_hash") != experiment.config_hash:
        return None
    return ExperimentResult(experiment, outputs.read_metrics(folder), manifest, folder)


class Checkpointer:
    """Saves the training carry and history at chunk boundaries, at most every
    `interval_s` seconds (and always at the last chunk), atomically."""

    def __init__(self, folder: Path, config_hash: str, total_chunks: int,
                 interval_s: float = CHECKPOINT_INTERVAL_S, on_save=None):
        self.path = Path(folder) / "checkpoint.npz"
        self.config_hash = config_hash
        self.total_chunks = total_chunks
        self.interval_s = interval_s
        self.on_save = on_save
        self._last = time.monotonic()

    def load(self, template_carry):
        """(chunks done, carry, history) from the checkpoint of this config, or None.
        `template_carry` gives the structure and dtypes (arrays or jax.ShapeDtypeStruct)."""
        from ddpg.fast_loop import History

        if not self.path.exists():
            return None
        with np.load(self.path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            if meta["config_hash"] != self.config_hash:
                return None
            leaves, treedef = jax.tree_util.tree_flatten(template_carry)
            if meta["num_leaves"] != len(leaves):
                return None
            restored = [np.asarray(data[f"carry_{i}"]) for i in range(len(leaves))]
            n_eval, n_chunks = meta["num_evaluations"], meta["chunks"]
            history = History(
                [data[f"test_returns_{i}"] for i in range(n_eval)],
                [data[f"test_trajectories_{i}"] for i in range(n_eval)],
                [data[f"train_returns_{i}"] for i in range(n_chunks)],
                [{k: data[f"metric_{k}_{i}"] for k in meta["metric_names"]} for i in range(n_chunks)])
        carry = jax.tree_util.tree_unflatten(
            treedef, [jax.numpy.asarray(x, dtype=t.dtype) for x, t in zip(restored, leaves)])
        return n_chunks, carry, history

    def due(self, chunks_done: int) -> bool:
        """Whether a save is due after `chunks_done` chunks: the interval has passed, or
        this is the last chunk. Asked first, so that no carry leaves the devices for
        nothing."""
        last = chunks_done == self.total_chunks
        return last or time.monotonic() - self._last >= self.interval_s

    def save(self, chunks_done: int, carry, history) -> None:
        arrays = {f"carry_{i}": np.asarray(x)
                  for i, x in enumerate(jax.tree_util.tree_leaves(jax.device_get(carry)))}
        metric_names = sorted(history.metrics[0]) if history.metrics else []
        for i, x in enumerate(history.test_returns):
            arrays[f"test_returns_{i}"] = x
        for i, x in enumerate(history.test_trajectories):
            arrays[f"test_trajectories_{i}"] = x
        for i, x in enumerate(history.train_returns):
            arrays[f"train_returns_{i}"] = x
        for i, m in enumerate(history.metrics):
            for k in metric_names:
                arrays[f"metric_{k}_{i}"] = m[k]
        meta = {"config_hash": self.config_hash, "chunks": chunks_done,
                "num_evaluations": len(history.test_returns), "metric_names": metric_names,
                "num_leaves": len(jax.tree_util.tree_leaves(carry))}
        arrays["meta"] = np.array(json.dumps(meta))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix="checkpoint.tmp-", suffix=".npz", dir=self.path.parent)
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, self.path)
        self._last = time.monotonic()
        if self.on_save is not None:
            self.on_save(chunks_done)


def run_experiment(experiment: Experiment, show_progress: bool = True,
                   checkpoint_interval_s: float | None = None) -> ExperimentResult:
    """Run (or resume) an experiment, checkpointing, and store its result atomically."""
    from tqdm.auto import tqdm

    from ddpg.fast_loop import train_mjx
    from ddpg.train import make_agent
    from tasks.cartpole_mjx import CartPoleMJX

    stored = load(experiment)
    if stored is not None:
        return stored
    work = work_folder(experiment.profile, experiment.name)
    work.mkdir(parents=True, exist_ok=True)
    status_path = work / "status.json"
    previous = read_json(status_path) or {}
    started = manifest_lib.now()
    total = experiment.run.total_steps
    status = {"state": "running", "experiment": experiment.name, "profile": experiment.profile,
              "config_hash": experiment.config_hash, "pid": os.getpid(),
              "host": socket.gethostname(), "started": started, "steps_done": 0,
              "total_steps": total,
              "resumed_from": previous.get("steps_done", 0)
              if previous.get("config_hash") == experiment.config_hash else 0}
    write_json_atomic(status_path, status)
    chunks = total // experiment.run.eval_every
    wall_start = time.time()

    def on_save(chunks_done):
        status["steps_done"] = chunks_done * experiment.run.eval_every
        status["wall_time_s"] = round(time.time() - wall_start, 1)
        write_json_atomic(status_path, status)

    checkpointer = Checkpointer(
        work, experiment.config_hash, chunks, on_save=on_save,
        interval_s=CHECKPOINT_INTERVAL_S if checkpoint_interval_s is None else checkpoint_interval_s)
    agent = make_agent(experiment.agent, experiment.task)
    try:
        with tqdm(total=total, unit="step", disable=not show_progress, smoothing=0.3,
                  desc=f"{experiment.name} [{experiment.profile}, {len(experiment.run.seeds)} seeds]"
                  ) as bar:
            result = train_mjx(agent, CartPoleMJX(experiment.task), experiment.run,
                               progress=bar.update, checkpointer=checkpointer)
    except BaseException as error:
        status.update(state="failed" if isinstance(error, Exception) else "interrupted",
                      error=repr(error)[:500], finished=manifest_lib.now())
        write_json_atomic(status_path, status)
        raise
    wall = time.time() - wall_start
    info = {"experiment": experiment.name, "profile": experiment.profile,
            "figure": experiment.figure, "config_hash": experiment.config_hash,
            "command": experiment.command, "git_commit": manifest_lib.git_commit(),
            "packages": manifest_lib.package_versions(),
            "device": manifest_lib.device_description(), "started": started,
            "finished": manifest_lib.now(), "wall_time_s": round(wall, 2),
            "peak_memory_gib": manifest_lib.peak_memory_gib(),
            "resumed_from_step": status["resumed_from"]}
    folder = outputs.write_run(result_folder(experiment.profile, experiment.name),
                               experiment.config_dict(), result, info)
    checkpointer.path.unlink(missing_ok=True)
    status.update(state="done", steps_done=total, finished=info["finished"],
                  wall_time_s=round(wall, 1))
    write_json_atomic(status_path, status)
    return ExperimentResult(experiment, outputs.read_metrics(folder), {**info, "status": "complete"},
                            folder)
