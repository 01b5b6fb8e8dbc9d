"""Cluster runs through submitit: one job per experiment, its seeds side by side inside
it (`ddpg.parallel`).

What the thesis's own job tool did from a notebook (its Figure 4.1): start jobs, list
them with their progress, abort them. The ``local`` executor runs the same jobs as
subprocesses of this machine; ``slurm`` submits them to a SLURM cluster; ``inline``
runs them one after another in this process.
"""
from __future__ import annotations

import dataclasses
import os
import signal
from pathlib import Path

from ddpg import manifest as manifest_lib
from ddpg import progress, runner, store
from ddpg.registry import Registry, experiments_path, load_registry

EXECUTORS = ("inline", "local", "slurm")


@dataclasses.dataclass(frozen=True)
class SlurmOptions:
    partition: str | None = None
    time_minutes: int = 24 * 60
    gpus: int = 0
    cpus: int = 2
    mem_gb: int = 16


def job_main(name: str, profile: str, experiments_file: str, results_root: str,
             trials: tuple[int, ...] | None = None) -> str:
    """What a submitted job runs (in its own process): run or resume one experiment."""
    os.environ["DDPG_EXPERIMENTS"] = experiments_file
    os.environ["DDPG_RESULTS"] = results_root
    experiment = load_registry(Path(experiments_file)).resolve(name, profile)
    result = runner.run_experiment(experiment, trials, show_progress=False)
    return str(result.folder)


def submit(names: list[str], profile: str, executor: str = "local",
           slurm: SlurmOptions | None = None, registry: Registry | None = None,
           trials: str | None = None) -> list[dict]:
    """Submit one job per experiment (of the trials `trials`, e.g. ``0-4``, or all);
    returns the job records written to .work/."""
    if executor not in EXECUTORS:
        raise ValueError(f"--executor: unknown {executor!r}; allowed: {', '.join(EXECUTORS)}")
    registry = registry or load_registry()
    experiments = [registry.resolve(n, profile) for n in names]  # validate all first
    groups = [None if trials is None else store.parse_trials(trials, len(e.run.seeds))
              for e in experiments]
    store.check_writable(profile)
    if executor == "inline":
        for experiment, group in zip(experiments, groups):
            runner.run_experiment(experiment, group)
        return []
    import submitit

    records = []
    for experiment, group in zip(experiments, groups):
        wanted = tuple(group or experiment.run.seeds)
        stored = store.inspect(experiment).result
        if stored is not None and set(wanted) <= set(stored.trials):
            print(f"{experiment.name}: already done for this config")
            continue
        # Jobs of other groups may run beside this one; a job of any of its trials may not.
        clashing = [j for j in _active_jobs(experiment) if set(j["trials"]) & set(wanted)]
        if clashing:
            raise ValueError(
                f"{experiment.name}: trials {store.format_trials(wanted)} overlap jobs already "
                "submitted: " + ", ".join(f"trials {store.format_trials(j['trials'])} "
                                          f"{_job_state(j)} (id {j['job_id']})" for j in clashing)
                + f"; cancel them first: python -m ddpg cancel {experiment.name} --profile {profile}")
        work = store.work_folder(profile, experiment.name)
        ex = submitit.AutoExecutor(folder=work / "submitit", cluster=executor)
        params = {"timeout_min": (slurm or SlurmOptions()).time_minutes,
                  "name": f"ddpg-{profile}-{experiment.name}"}
        if executor == "slurm":
            options = slurm or SlurmOptions()
            params.update(slurm_partition=options.partition, gpus_per_node=options.gpus,
                          cpus_per_task=options.cpus, mem_gb=options.mem_gb)
            params = {k: v for k, v in params.items() if v is not None}
        ex.update_parameters(**params)
        job = ex.submit(job_main, experiment.name, profile, str(registry.path),
                        str(store.results_root()), group)
        record = {"experiment": experiment.name, "profile": profile, "executor": executor,
                  "job_id": str(job.job_id), "submitted": manifest_lib.now(),
                  "trials": list(wanted), "config_hash": experiment.config_hash,
                  "folder": str(work / "submitit")}
        store.write_json_atomic(store.run_folder(experiment, wanted) / "job.json", record)
        records.append(record)
    return records


def _job_records(experiment) -> list[dict]:
    """The job records of this config: one per submitted run (all trials, or a group),
    oldest first; a record written before groups covers all trials."""
    work = store.work_folder(experiment.profile, experiment.name)
    found = [store.read_json(p) for p in [work / "job.json", *work.glob("trials-*/job.json")]]
    records = [dict(r, trials=r.get("trials") or list(experiment.run.seeds))
               for r in found if r and r.get("config_hash") == experiment.config_hash]
    return sorted(records, key=lambda r: r.get("submitted", ""))


def _active_jobs(experiment) -> list[dict]:
    return [r for r in _job_records(experiment) if _job_state(r) in ("queued", "running")]


def _pid_alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except (OSError, ValueError, TypeError):
        return False
    # A zombie (exited, not yet reaped by its parent) is not running.
    try:
        with open(f"/proc/{int(pid)}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return True


def _job_state(record: dict) -> str:
    """queued / running / finished / failed / cancelled, as the scheduler sees it."""
    if record.get("cancelled"):
        return "cancelled"
    if record["executor"] == "local":
        return "running" if _pid_alive(record["job_id"]) else "finished"
    import submitit

    state = submitit.SlurmJob(Path(record["folder"]), record["job_id"]).state.upper()
    if state in ("PENDING", "REQUEUED", "CONFIGURING"):
        return "queued"
    if state in ("RUNNING", "COMPLETING"):
        return "running"
    if state.startswith("CANCELLED"):
        return "cancelled"
    if state in ("COMPLETED",):
        return "finished"
    return "failed" if state not in ("UNKNOWN",) else "queued"


def run_status(profile: str, name: str, registry: Registry) -> dict:
    """One row of `python -m ddpg status`; never raises on what it finds on disk."""
    experiment = registry.resolve(name, profile)
    work = store.work_folder(profile, name)
    status = _latest_status(work)
    declared = len(experiment.run.seeds)
    found = store.inspect(experiment)
    # The figure, trials stored and declared, and steps per trial are the tally's (one
    # inspection for the row and for the summary lines under the table).
    row = {"experiment": name, "profile": profile,
           "tally": progress.of_inspection(name, experiment, found),
           "progress": 0.0, "wall_time_s": None, "device": None, "job": None, "problem": None}
    if found.state == "damaged":
        row.update(state="damaged", problem=found.problem)
        return row
    stored = found.result
    if stored is not None:
        row.update(wall_time_s=stored.wall_time_s,
                   device=describe_device(stored.groups[-1].get("device") or {}),
                   finished=max(g.get("finished") or "" for g in stored.groups))
        if stored.complete:
            row.update(state="done", progress=1.0)
            return row
        row["progress"] = len(stored.trials) / declared
    current = status.get("config_hash") == experiment.config_hash
    # Every unfinished run of this config adds its checkpointed share (groups may run at
    # once), each trial counted once.
    counted = set(stored.trials) if stored is not None else set()
    for run in sorted(_statuses(work), key=lambda s: s.get("started", ""), reverse=True):
        trials = set(run.get("trials") or experiment.run.seeds)
        if (run.get("config_hash") != experiment.config_hash or run.get("state") == "done"
                or trials & counted):
            continue
        counted |= trials
        row["progress"] += (run.get("steps_done", 0) / max(1, experiment.run.total_steps)
                            * len(trials) / declared)
    if current and status.get("state") != "done" and stored is None:
        row["wall_time_s"] = status.get("wall_time_s")
    job_state = _jobs_state(experiment, stored, status)
    if job_state is not None:
        row["job"], row["state"] = job_state
        return row
    if current and status.get("state") == "running":
        row["state"] = "running" if _pid_alive(status.get("pid")) else "interrupted"
    elif stored is not None:
        row["state"] = "partial"
    elif current:
        row["state"] = status.get("state", "not run")
    else:
        row["state"] = found.state  # stale (a result of an older config) or not run
    return row


def _jobs_state(experiment, stored, latest_status) -> tuple[str, str] | None:
    """The jobs column and the state they give, or None where no job speaks for the
    experiment now (none submitted, or superseded by a later run, inline say)."""
    states = [(r, _job_state(r)) for r in _job_records(experiment)]  # asks the scheduler once
    active = [(r, state) for r, state in states if state in ("queued", "running")]
    if active:
        ids = ", ".join(f"{r['executor']}:{r['job_id']}" for r, _ in active)
        # A running job has started training once its run's status file says so.
        training = any(state == "running" and (store.read_json(
            store.run_folder(experiment, r["trials"]) / "status.json") or {}).get("state") == "running"
            for r, state in active)
        return ids, "running" if training else "queued"
    if not states:
        return None
    last, state = states[-1]
    if last.get("cancelled") and latest_status.get("started", "") > last["cancelled"]:
        return None  # a later run (inline, say) superseded the cancelled job
    if state == "finished":
        if stored is not None and set(last["trials"]) <= set(stored.trials):
            return None  # its trials are stored: the result's own state says the rest
        state = "failed"  # the job ended without storing its trials
    return f"{last['executor']}:{last['job_id']}", state


def _statuses(work: Path) -> list[dict]:
    """The status files of the experiment's runs: of all its trials, and of each group
    (each keeps its own in a subfolder)."""
    found = [store.read_json(p) for p in [work / "status.json", *work.glob("trials-*/status.json")]]
    return [s for s in found if s]


def _latest_status(work: Path) -> dict:
    """The status file of the experiment's most recent run."""
    return max(_statuses(work), key=lambda s: s.get("started", ""), default={})


def describe_device(device: dict) -> str:
    if device.get("platform") == "cpu":
        return f"CPU: {device.get('cpu', '?')}, {device.get('cpu_count', '?')} cores"
    return f"{device.get('platform', '?').upper()}: {device.get('device_kind', '?')}"


def status_table(profiles: list[str] | None = None, registry: Registry | None = None,
                 names: list[str] | None = None) -> list[dict]:
    """One row per profile and experiment (all declared, or `names`)."""
    registry = registry or load_registry()
    profiles = profiles or list(registry.profiles)
    return [run_status(p, n, registry) for p in profiles for n in names or registry.names]


def cancel(name: str, profile: str, registry: Registry | None = None) -> str:
    """Cancel every queued or running job of the experiment (each group's, if several)."""
    registry = registry or load_registry()
    experiment = registry.resolve(name, profile)
    active = _active_jobs(experiment)
    if not active:
        raise ValueError(f"{name}: no queued or running job to cancel in profile {profile!r}")
    for job in active:
        folder = store.run_folder(experiment, job["trials"])
        status = store.read_json(folder / "status.json") or {}
        if job["executor"] == "local":
            # submitit's job environment ignores SIGTERM (SLURM's warning before
            # preemption), so the training process is killed outright; its checkpoint
            # stays for a resume.
            training = status.get("pid") if status.get("state") == "running" else None
            for pid, sig in ((training, signal.SIGKILL), (job["job_id"], signal.SIGINT)):
                if pid is not None and _pid_alive(pid):
                    os.kill(int(pid), sig)
        else:
            import submitit

            submitit.SlurmJob(Path(job["folder"]), job["job_id"]).cancel(check=False)
        job["cancelled"] = manifest_lib.now()
        store.write_json_atomic(folder / "job.json", job)
        if status:
            status.update(state="cancelled", finished=job["cancelled"])
            store.write_json_atomic(folder / "status.json", status)
    return "; ".join(f"cancelled {name} ({j['executor']} job {j['job_id']}, trials "
                     f"{store.format_trials(j['trials'])})" for j in active)


def format_table(rows: list[dict]) -> str:
    # The longest name and the longest figure set their columns' widths.
    width = max([34] + [len(r["experiment"]) for r in rows])
    figure = max([16] + [len(r["tally"].figure) for r in rows])
    header = f"{'profile':<7} {'experiment':<{width}} {'figure':<{figure}} {'state':<12} " \
             f"{'progress':>8} {'wall time':>10} {'size':>8}  device"
    lines = [header, "-" * len(header)]
    for r in rows:
        wall = "" if r["wall_time_s"] is None else f"{r['wall_time_s']:.0f} s"
        state, tally = r["state"], r["tally"]
        if tally.trials_stored and state != "done":  # partial, or adding trials now
            state += f" {tally.trials_stored}/{tally.trials_declared}"
        size = f"{tally.bytes_stored / 1e6:.2f} MB" if tally.bytes_stored else ""
        lines.append(f"{r['profile']:<7} {r['experiment']:<{width}} {tally.figure:<{figure}} {state:<12} "
                     f"{100 * r['progress']:>7.0f}% {wall:>10} {size:>8}  {r['device'] or ''}")
        if r.get("problem"):
            lines.append(f"{'':<8}{r['problem']}; {registry_command(r)} regenerates it")
    return "\n".join(lines)


def registry_command(row: dict) -> str:
    return f"python -m ddpg run {row['experiment']} --profile {row['profile']}"


__all__ = ["submit", "status_table", "cancel", "format_table", "EXECUTORS", "SlurmOptions",
           "experiments_path"]
