"""Running a declared analysis (`ddpg.analysis`) and storing its result, checksummed, under
results/analysis/NAME/."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ddpg import manifest as manifest_lib
from ddpg import outputs, store
from ddpg.analysis import Analysis
from tasks import objective

RESULT = "result.npz"


def results_folder(name: str) -> Path:
    return store.results_root() / "analysis" / name


def load(analysis: Analysis) -> dict | None:
    """The stored result of exactly this analysis, or None (missing, incomplete, stale)."""
    folder = results_folder(analysis.name)
    manifest = store.read_json(folder / "manifest.json") or {}
    if manifest.get("status") != "complete" or manifest.get("config_hash") != analysis.config_hash:
        return None
    store.verify(folder, manifest, analysis.command)
    arrays = store.read_npz(folder, RESULT, analysis.command)
    return {"analysis": analysis, "manifest": manifest, **arrays}


def run(analysis: Analysis, show_progress: bool = True) -> dict:
    """Search every setting, then store the result atomically (a temporary folder renamed
    into place: an interrupted run leaves nothing that looks complete)."""
    from tqdm.auto import tqdm

    started, wall_start = manifest_lib.now(), time.time()
    settings = analysis.settings()
    n_r, n_g = len(analysis.rewards), len(analysis.discounts)
    shape = (len(analysis.control_timesteps), n_r, n_g, len(objective.CLASSES))
    arrays = {"returns": np.full(shape, np.nan), "capture_step": np.full(shape, -1, np.int32),
              "hanging_still": np.full(shape[:3], np.nan)}
    total = len(analysis.control_timesteps) * len(objective.CLASSES) * analysis.search.iterations
    with tqdm(total=total, disable=not show_progress, desc=f"analysis {analysis.name}") as bar:
        for d, step in enumerate(analysis.control_timesteps):
            task = analysis.task(step)
            horizon = task.episode_length
            states = np.zeros((n_r, n_g, len(objective.CLASSES), horizon, 4), np.float32)
            actions = np.zeros((n_r, n_g, len(objective.CLASSES), horizon), np.float32)
            history = np.full((n_r, n_g, len(objective.CLASSES), analysis.search.iterations), np.nan)
            for c, klass in enumerate(objective.CLASSES):
                found = objective.search_class(task, klass, settings, analysis.search,
                                               seed=analysis.seed + 1000 * d + c,
                                               progress=lambda i, n: bar.update(1))
                for i, res in enumerate(found):
                    r, g = divmod(i, n_g)
                    arrays["returns"][d, r, g, c] = res["return"]
                    arrays["capture_step"][d, r, g, c] = res["capture_step"]
                    states[r, g, c] = res["states"]
                    actions[r, g, c] = res["actions"]
                    history[r, g, c] = res["history"]
            for i, value in enumerate(objective.hanging_still_returns(task, settings)):
                r, g = divmod(i, n_g)
                arrays["hanging_still"][d, r, g] = value
            arrays[f"states_{d}"], arrays[f"actions_{d}"], arrays[f"history_{d}"] = states, actions, history
    info = {"analysis": analysis.name, "config_hash": analysis.config_hash,
            "config": analysis.config_dict(),
            **manifest_lib.run_record(analysis.command, started, time.time() - wall_start)}
    _write(results_folder(analysis.name), arrays, info)
    return load(analysis)


def _write(folder: Path, arrays: dict, manifest: dict) -> None:
    outputs.write_checksummed_folder(
        folder, {RESULT: lambda p: np.savez_compressed(p, **arrays)}, manifest)
