"""Trials of an experiment: ranges as a user writes them (``0-4``, ``0,2,5-6``), and the
locks that keep two runs from training the same trial at once.

A run holds one lock file per trial (``<folder>/trial-<n>.lock``) under `fcntl.flock`:
the kernel drops it when the process ends, however it ends, so a killed run never leaves
a trial marked as taken. `ddpg.experiments.store.locks_folder` says where the files are.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
from pathlib import Path

from ddpg.experiments import manifest as manifest_lib


class RunInProgress(RuntimeError):
    """Another process is running some of the same trials of the same experiment."""
def parse_trials(text: str, available: int) -> tuple[int, ...]:
    """``0-4``, ``7`` or ``0,2,5-6`` -> sorted trial indices, each in 0..available-1."""
    where = "--trials"
    trials: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        try:
            if "-" in part:
                low, high = (int(x) for x in part.split("-", 1))
                if low > high:
                    raise ValueError
                trials.update(range(low, high + 1))
            else:
                trials.add(int(part))
        except ValueError:
            raise ValueError(f"{where}: expected trial numbers such as 0-4, 7 or 0,2,5-6, "
                             f"got {text!r}") from None
    bad = sorted(t for t in trials if not 0 <= t < available)
    if bad:
        raise ValueError(f"{where}: trials must be 0 to {available - 1} for this profile, "
                         f"got {', '.join(map(str, bad))}")
    return tuple(sorted(trials))


def format_trials(trials) -> str:
    """(0, 1, 2, 4) -> ``0-2,4``."""
    trials = sorted(trials)
    runs, start = [], None
    for i, t in enumerate(trials):
        if start is None:
            start = t
        if i + 1 == len(trials) or trials[i + 1] != t + 1:
            runs.append(str(start) if start == t else f"{start}-{t}")
            start = None
    return ",".join(runs)


@contextlib.contextmanager
def file_lock(path: Path, blocking: bool = True):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            f.seek(0)
            yield None, f.read()
            return
        try:
            yield f, None
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


@contextlib.contextmanager
def trial_locks(folder: Path, trials, label: str):
    """Hold one lock per trial for a run's lifetime: a second run of any of the same
    trials (same experiment and profile) is refused at once, naming the running one.
    The operating system drops a lock when its process dies, so a killed run never
    blocks the next. `label` names the experiment in that refusal."""
    me = {"pid": os.getpid(), "host": socket.gethostname(), "started": manifest_lib.now(),
          "trials": format_trials(trials)}
    with contextlib.ExitStack() as stack:
        for trial in trials:
            f, holder = stack.enter_context(file_lock(folder / f"trial-{trial}.lock", blocking=False))
            if f is None:
                who = _describe_holder(holder)
                raise RunInProgress(f"{label}: trial {trial} is "
                                    f"already being run ({who}); wait for it to finish or stop it")
            f.seek(0)
            f.truncate()
            f.write(json.dumps(me))
            f.flush()
        yield


def trials_being_run(folder: Path, trials) -> tuple[int, ...]:
    """The trials of `trials` whose lock a run holds now (this machine's, or one sharing
    this store's folder). Probing takes each free lock and drops it at once."""
    busy = []
    for trial in trials:
        path = folder / f"trial-{trial}.lock"
        if path.exists():
            with file_lock(path, blocking=False) as (f, _):
                if f is None:
                    busy.append(trial)
    return tuple(busy)


def _describe_holder(text: str | None) -> str:
    try:
        holder = json.loads(text or "")
        return (f"process {holder['pid']} on {holder['host']}, trials {holder['trials']}, "
                f"since {holder['started']}")
    except (ValueError, KeyError, TypeError):
        return "by another process"
