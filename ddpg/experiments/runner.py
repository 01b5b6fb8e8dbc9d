"""Running a declared experiment: the agent, the environment, progress, the status file,
the checkpoint, and the group of trials it hands to the store.

A run may cover all of an experiment's trials or a group of them (``trials``); trials
already stored for this config are not run again. Everything that can refuse a run
refuses before training starts: a results folder that cannot be written, another run of
the same trials in progress.
"""
from __future__ import annotations

import dataclasses
import os
import socket
import sys
import time

from tqdm.auto import tqdm

from ddpg.experiments import manifest as manifest_lib, scoring, store
from ddpg.experiments.registry import Experiment
from ddpg.experiments.store import ExperimentResult
from ddpg.experiments.trials import format_trials, trial_locks
from ddpg.training import checkpoint, outputs
from ddpg.training.mjx_loop import train_mjx
from ddpg.training.train import make_agent
from tasks.cartpole_mjx import CartPoleMJX


def run_experiment(experiment: Experiment, trials: tuple[int, ...] | None = None,
                   show_progress: bool = True,
                   checkpoint_interval_s: float | None = None) -> ExperimentResult:
    """Run (or resume) the experiment's trials that are not stored yet, of `trials` (all
    by default), checkpointing, and merge them into the stored result atomically."""
    declared = tuple(experiment.run.seeds)
    wanted = declared if trials is None else tuple(sorted(trials))
    unknown = sorted(set(wanted) - set(declared))
    if unknown:
        raise ValueError(f"trials: {experiment.name} [{experiment.profile}] has trials "
                         f"{format_trials(declared)}, not {format_trials(unknown)}")
    store.check_writable(experiment.profile)
    stored, moved = store.load_setting_aside_damaged(experiment)
    if moved is not None:
        print(f"{experiment.name} [{experiment.profile}]: the stored result was damaged; "
              f"it was moved to {moved} and is produced again", file=sys.stderr)
    missing = tuple(t for t in wanted if stored is None or t not in stored.trials)
    if not missing:
        return stored
    with trial_locks(store.locks_folder(experiment), missing,
                     f"{experiment.name} [{experiment.profile}]"):
        return _run_group(experiment, missing, show_progress, checkpoint_interval_s)


def _run_group(experiment, trials, show_progress, checkpoint_interval_s) -> ExperimentResult:
    whole = trials == tuple(experiment.run.seeds)
    work = store.run_folder(experiment, trials)
    work.mkdir(parents=True, exist_ok=True)
    # A checkpoint serves only the same config and the same group of trials.
    key = experiment.config_hash if whole else f"{experiment.config_hash}:{format_trials(trials)}"
    status_path = work / "status.json"
    started = manifest_lib.now()
    run = dataclasses.replace(experiment.run, seeds=trials)
    total = run.total_steps
    status = {"state": "running", "experiment": experiment.name, "profile": experiment.profile,
              "config_hash": experiment.config_hash, "trials": list(trials), "pid": os.getpid(),
              "host": socket.gethostname(), "started": started, "steps_done": 0,
              "total_steps": total, "resumed_from": 0}
    store.write_json_atomic(status_path, status)
    chunks = total // run.eval_every
    wall_start = time.time()

    def on_save(chunks_done):
        # Only the checkpoint says where this run resumed (see Checkpointer.resumed_chunks);
        # it has been loaded by the first save.
        status["resumed_from"] = checkpointer.resumed_chunks * run.eval_every
        status["steps_done"] = chunks_done * run.eval_every
        status["wall_time_s"] = round(time.time() - wall_start, 1)
        store.write_json_atomic(status_path, status)

    checkpointer = checkpoint.Checkpointer(
        work, key, chunks, on_save=on_save,
        interval_s=checkpoint.CHECKPOINT_INTERVAL_S if checkpoint_interval_s is None
        else checkpoint_interval_s)
    agent = make_agent(experiment.agent, experiment.task)
    label = "" if whole else f", trials {format_trials(trials)}"
    try:
        with tqdm(total=total, unit="step", disable=not show_progress, smoothing=0.3,
                  desc=f"{experiment.name} [{experiment.profile}, {len(trials)} seeds{label}]"
                  ) as bar:
            result = train_mjx(agent, CartPoleMJX(experiment.task), run,
                               progress=bar.update, checkpointer=checkpointer)
        wall = time.time() - wall_start
        resumed_from = checkpointer.resumed_chunks * run.eval_every
        command = experiment.command + ("" if whole else f" --trials {format_trials(trials)}")
        group = store.group_info(experiment, trials, started, wall, resumed_from, command)
        # A native_score experiment's policies are scored as they are stored (their
        # networks are not kept).
        stored = store.write_trials(experiment, trials, result.arrays(),
                                    outputs.flatten_params(result.final_state), group,
                                    score=scoring.with_native_scores)
    except BaseException as error:
        status.update(state="failed" if isinstance(error, Exception) else "interrupted",
                      error=repr(error)[:500], finished=manifest_lib.now())
        try:
            store.write_json_atomic(status_path, status)
        except outputs.StorageFull:
            pass  # no room to say so: the error that stopped the run says it
        raise
    checkpointer.path.unlink(missing_ok=True)
    status.update(state="done", steps_done=total, finished=group["finished"],
                  wall_time_s=round(wall, 1))
    store.write_json_atomic(status_path, status)
    return stored
