"""The table of `python -m ddpg status`: one row per experiment and profile, with its state
(done, partial, running, queued, interrupted, failed, damaged, stale, not run), progress,
wall time, size and device, read from the store, the runs' status files and the jobs'
records, never raising on what it finds on disk.
"""
from __future__ import annotations

from pathlib import Path

from ddpg.experiments import jobs, manifest as manifest_lib, progress, store
from ddpg.experiments.registry import Registry, load_registry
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
                   device=manifest_lib.device_label(stored.groups[-1].get("device")),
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
        row["state"] = "running" if jobs.pid_alive(status.get("pid")) else "interrupted"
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
    states = [(r, jobs.job_state(r)) for r in jobs.job_records(experiment)]  # asks the scheduler once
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


def status_table(profiles: list[str] | None = None, registry: Registry | None = None,
                 names: list[str] | None = None) -> list[dict]:
    """One row per profile and experiment (all declared, or `names`)."""
    registry = registry or load_registry()
    profiles = profiles or list(registry.profiles)
    return [run_status(p, n, registry) for p in profiles for n in names or registry.names]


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
