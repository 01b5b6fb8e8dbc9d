"""Cluster runs through submitit: one job per experiment, its seeds side by side inside
it (`ddpg.training.seed_layout`).

What the thesis's own job tool did from a notebook (its Figure 4.1): start jobs and abort
them (`ddpg.experiments.status` lists them with their progress). The ``local`` executor runs the same jobs as
subprocesses of this machine; ``slurm`` submits them to a SLURM cluster; ``inline``
runs them one after another in this process.
"""
from __future__ import annotations

import dataclasses
import os
import signal
from pathlib import Path

from ddpg.experiments import manifest as manifest_lib, runner, store
from ddpg.experiments.registry import Registry, load_registry
from ddpg.experiments.trials import format_trials, parse_trials
from ddpg.training.train import free_compiled_programs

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
    groups = [None if trials is None else parse_trials(trials, len(e.run.seeds))
              for e in experiments]
    store.check_writable(profile)
    if executor == "inline":
        for experiment, group in zip(experiments, groups):
            try:
                runner.run_experiment(experiment, group)
            finally:
                # Each experiment compiles programs of its own shapes, and each holds
                # memory mappings of its machine code; kept, they fill the kernel's limit
                # on mappings (vm.max_map_count, 65530 by default) some 25 experiments
                # into a run of the whole suite, and LLVM aborts. They are freed here.
                free_compiled_programs()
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
        clashing = [j for j in active_jobs(experiment) if set(j["trials"]) & set(wanted)]
        if clashing:
            raise ValueError(
                f"{experiment.name}: trials {format_trials(wanted)} overlap jobs already "
                "submitted: " + ", ".join(f"trials {format_trials(j['trials'])} "
                                          f"{job_state(j)} (id {j['job_id']})" for j in clashing)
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


def job_records(experiment) -> list[dict]:
    """The job records of this config: one per submitted run (all trials, or a group),
    oldest first; a record written before groups covers all trials."""
    work = store.work_folder(experiment.profile, experiment.name)
    found = [store.read_json(p) for p in [work / "job.json", *work.glob("trials-*/job.json")]]
    records = [dict(r, trials=r.get("trials") or list(experiment.run.seeds))
               for r in found if r and r.get("config_hash") == experiment.config_hash]
    return sorted(records, key=lambda r: r.get("submitted", ""))


def active_jobs(experiment) -> list[dict]:
    return [r for r in job_records(experiment) if job_state(r) in ("queued", "running")]


def pid_alive(pid) -> bool:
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


def job_state(record: dict) -> str:
    """queued / running / finished / failed / cancelled, as the scheduler sees it."""
    if record.get("cancelled"):
        return "cancelled"
    if record["executor"] == "local":
        return "running" if pid_alive(record["job_id"]) else "finished"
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


def cancel(name: str, profile: str, registry: Registry | None = None) -> str:
    """Cancel every queued or running job of the experiment (each group's, if several)."""
    registry = registry or load_registry()
    experiment = registry.resolve(name, profile)
    active = active_jobs(experiment)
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
                if pid is not None and pid_alive(pid):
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
                     f"{format_trials(j['trials'])})" for j in active)


