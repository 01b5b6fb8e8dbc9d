"""Command line: ``python -m ddpg train|run|merge|analyse|status|plan|compact|cancel ...``.

Everything is validated before anything runs or is written: an unknown reward, a
mistyped config field, a negative step count or a batch larger than the memory fails
at once with a message that names the field and what it allows.
"""
from __future__ import annotations

import argparse
import dataclasses
import fnmatch
import sys
from pathlib import Path

from ddpg.agents import config as config_lib
from ddpg.cli import fields as cli_fields
from ddpg.experiments import manifest
from ddpg.experiments.store import DamagedResult
from ddpg.experiments.trials import RunInProgress, format_trials, trials_being_run
from ddpg.training import outputs
from ddpg.training.run_config import CHOICES as RUN_CHOICES, RunConfig
from tasks.config import CHOICES as TASK_CHOICES
from tasks.config import TaskConfig


def _key_values(pairs, flag):
    out = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise ValueError(f"{flag}: expected NAME=VALUE, got {pair!r}")
        key, value = pair.split("=", 1)
        out[key.strip()] = value.strip()
    return out


def _numbers(params: dict, flag: str) -> dict:
    out = {}
    for key, value in params.items():
        try:
            out[key] = float(value)
        except ValueError:
            raise ValueError(f"{flag} {key}: must be a number, got {value!r}") from None
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m ddpg", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train DDPG or DQN on the cart-pole and write the results",
                       description="Train DDPG or DQN on the cart-pole and write the results. "
                       "Every field of the agent's config (Table 4.1), of the task and of the "
                       "run is a flag; values are checked by the config, with its messages.")
    t.add_argument("--algorithm", default="ddpg", help=f"one of {', '.join(config_lib.CONFIGS)}")
    t.add_argument("--out", type=Path, required=True, help="output folder")
    t.add_argument("--overwrite", action="store_true", help="replace a complete output folder")
    t.add_argument("--no-progress", action="store_true")
    t.add_argument("--set", action="append", metavar="FIELD=VALUE", dest="overrides",
                   help="any field of the algorithm's config, e.g. batch_size=64 (repeatable; "
                        "the same as its own flag)")
    t.add_argument("--reward-param", action="append", metavar="NAME=VALUE",
                   help="a parameter of the reward (TaskConfig.reward_params), e.g. magnitude=4 "
                        "or shift=-0.5 (repeatable)")
    cli_fields.add_config_flags(t, "agent", {a: c for a, c in config_lib.CONFIGS.items()},
                                config_lib.CHOICES)
    cli_fields.add_config_flags(t, "task", {"task": TaskConfig}, TASK_CHOICES,
                                skip=("reward_params",))
    cli_fields.add_config_flags(t, "run", {"run": RunConfig}, RUN_CHOICES,
                                aliases={"total_steps": ("--steps",)}, nargs={"seeds": "+"})
    r = sub.add_parser("run", help="run declared experiments (experiments.yaml), one job each")
    r.add_argument("names", nargs="*", help="experiment names (or --all)")
    r.add_argument("--all", action="store_true", help="every declared experiment")
    r.add_argument("--profile", default="smoke", help="a profile of experiments.yaml")
    r.add_argument("--trials", default=None, metavar="TRIALS",
                   help="run only these trials (seeds) of the profile, e.g. 0-4 or 0,2,5-6; "
                        "each group is merged into the stored result (default: every trial "
                        "not stored yet)")
    r.add_argument("--executor", default="inline",
                   help="inline (here, one after another), local (subprocess jobs) or slurm")
    r.add_argument("--partition", default=None, help="SLURM partition")
    r.add_argument("--time", type=int, default=24 * 60, help="job time limit, minutes")
    r.add_argument("--gpus", type=int, default=0, help="GPUs per SLURM job")
    r.add_argument("--experiments", type=Path, default=None, help="another experiments file")
    m = sub.add_parser("merge", help="merge results produced elsewhere (another machine's "
                                     "results/<profile>/ folder) into this store as trial groups")
    m.add_argument("folder", type=Path, help="a results folder: <profile>/<experiment>/ inside")
    m.add_argument("--experiments", type=Path, default=None, help="another experiments file")
    a = sub.add_parser("analyse", help="run a declared analysis of the task (experiments.yaml)")
    a.add_argument("name", help="the analysis's name")
    a.add_argument("--experiments", type=Path, default=None, help="another experiments file")
    a.add_argument("--no-progress", action="store_true")
    s = sub.add_parser("status", help="list declared runs: state, progress, wall time (by "
                                      "default what the book reads and whatever else is stored)")
    s.add_argument("names", nargs="*", help="only experiments matching these names or shell "
                   "patterns, e.g. 'bridge_*', in every profile (or --profile's)")
    s.add_argument("--profile", default=None, help="only this profile (what the book reads "
                   "there and whatever else is stored, unless names or --all are given)")
    shown = s.add_mutually_exclusive_group()
    shown.add_argument("--book", action="store_true",
                       help="only what the book reads: the evaluation's experiments in the full "
                            "profile, the pilots and the bridge in the pilot profile (no names "
                            "or --profile)")
    shown.add_argument("--all", action="store_true",
                       help="every declared experiment in every profile (or --profile's), "
                            "stored or not")
    s.add_argument("--experiments", type=Path, default=None)
    k = sub.add_parser("compact", help="write stored results again in the current storage "
                                       "format (trajectories thinned, networks dropped where "
                                       "the profile keeps none); nothing is trained")
    k.add_argument("names", nargs="*", help="only experiments matching these names or shell "
                   "patterns (default: all)")
    k.add_argument("--profile", default=None, help="only this profile")
    k.add_argument("--experiments", type=Path, default=None)
    pl = sub.add_parser("plan", help="the missing trials of a suite as groups, in order, with "
                                     "the time each should take here; --run runs, one after "
                                     "another, those that fit in --hours")
    pl.add_argument("names", nargs="*", help="experiments or shell patterns, in the order to run "
                    "them (default: what the book reads in the profile, in the book's order)")
    pl.add_argument("--profile", default="full", help="a profile of experiments.yaml")
    pl.add_argument("--group", type=int, default=None, metavar="TRIALS",
                    help="trials per group (default: this machine's devices, one seed each)")
    pl.add_argument("--hours", type=float, default=None,
                    help="only the groups whose estimates, added up in order, fit in these hours")
    pl.add_argument("--run", action="store_true",
                    help="run the planned groups here, each merged into the store as it ends; "
                         "with --hours, a group starts only if its estimate fits the time left")
    pl.add_argument("--experiments", type=Path, default=None)
    c = sub.add_parser("cancel", help="cancel the queued or running jobs of an experiment")
    c.add_argument("name")
    c.add_argument("--profile", default="smoke")
    c.add_argument("--experiments", type=Path, default=None)
    return parser


def run_command(args) -> int:
    from ddpg.experiments import jobs, status
    from ddpg.experiments.registry import load_registry

    registry = load_registry(args.experiments)
    if args.all == bool(args.names):
        raise ValueError("run: give experiment names or --all, not both or neither")
    names = registry.names if args.all else args.names
    options = jobs.SlurmOptions(partition=args.partition, time_minutes=args.time, gpus=args.gpus)
    records = jobs.submit(names, args.profile, args.executor, options, registry, args.trials)
    for record in records:
        print(f"submitted {record['experiment']} [{record['profile']}]: "
              f"{record['executor']} job {record['job_id']}")
    if args.executor == "inline":
        # The experiments just run, not every declared one.
        print(status.format_table(status.status_table([args.profile], registry, list(names))))
    return 0


def merge_command(args) -> int:
    from ddpg.experiments import scoring, store
    from ddpg.experiments.registry import load_registry

    registry = load_registry(args.experiments)
    folders = sorted(p.parent for p in Path(args.folder).glob("*/*/manifest.json")
                     if p.parent.parent.name != ".work")
    if not folders:
        raise ValueError(f"merge: {args.folder} holds no results (<profile>/<experiment>/manifest.json)")
    for folder in folders:
        profile, name = folder.parent.name, folder.name
        if profile not in registry.profiles:
            # results/analysis/NAME: an analysis is one whole result, not trial groups.
            print(f"skipped {profile}/{name}: not a profile's experiment (an analysis is "
                  "copied whole, or run again, not merged)")
            continue
        experiment = registry.resolve(name, profile)
        merged = store.import_result(experiment, folder, score=scoring.with_native_scores)
        print(f"merged {name} [{profile}]: now trials {format_trials(merged.trials)} "
              f"of {len(experiment.run.seeds)}")
    return 0


def analyse_command(args) -> int:
    from ddpg.experiments import analysis_run
    from ddpg.experiments.registry import load_registry

    spec = load_registry(args.experiments).resolve_analysis(args.name)
    result = analysis_run.run(spec, show_progress=not args.no_progress)
    print(f"wrote {analysis_run.results_folder(spec.name)} in "
          f"{result['manifest']['wall_time_s']:.0f} s")
    return 0


def status_command(args) -> int:
    from ddpg.experiments import progress, status
    from ddpg.experiments.registry import load_registry

    registry = load_registry(args.experiments)
    if args.book and (args.names or args.profile):
        raise ValueError("status: --book chooses the experiments and profiles itself; "
                         "give it no names and no --profile")
    if args.book:
        suites = progress.book_suites(registry)
    else:
        profiles, names = _selection(args, registry)
        suites = {p: tuple(names or registry.names) for p in profiles or list(registry.profiles)}
    rows = [row for profile, chosen in suites.items()
            for row in status.status_table([profile], registry, list(chosen))]
    if not (args.book or args.all or args.names):
        # The default, in every profile or --profile's: what the book reads, and any other
        # run that has something stored or in progress; every declared run (117 rows)
        # hides both, and its size line would count runs nobody means to make (the
        # bridge's points in the full profile), as `plan` does not.
        book = {(p, n) for p, names in progress.book_suites(registry).items() for n in names}
        rows = [r for r in rows if (r["profile"], r["experiment"]) in book or r["state"] != "not run"]
    print(status.format_table(rows))
    # What the rows shown add up to, per profile (each row carries its Progress, so the
    # store is read once): select a suite to plan it.
    # The other profiles' rows rate the experiments of their shape that this one has not run.
    for profile in dict.fromkeys(r["profile"] for r in rows):
        print(progress.summary_line(
            [r["tally"] for r in rows if r["profile"] == profile], profile,
            tuple(r["tally"] for r in rows if r["profile"] != profile)))
    # Smoke results are rebuilt wherever the book is built, never committed: not counted.
    committed = {p: [r["tally"] for r in rows if r["profile"] == p]
                 for p in dict.fromkeys(r["profile"] for r in rows) if p != registry.book.fallback}
    if committed:
        print(progress.size_line(committed))
    return 0


def plan_command(args) -> int:
    import time

    import jax

    from ddpg.experiments import jobs, plan, progress, store
    from ddpg.experiments.registry import load_registry

    registry = load_registry(args.experiments)
    if args.profile not in registry.profiles:
        raise ValueError(f"--profile: unknown {args.profile!r}; allowed: {', '.join(registry.profiles)}")
    if args.hours is not None and not args.hours > 0:
        raise ValueError(f"--hours: must be a number of hours > 0, got {args.hours!r}")
    names = _ordered_names(args.names, registry) if args.names else list(
        progress.book_suites(registry).get(args.profile) or registry.names)
    device = jax.devices()[0]
    devices = jax.device_count()
    size = devices if args.group is None else args.group
    rows = progress.suite_progress(names, args.profile, registry)
    model = manifest.cpu_model() if device.platform == "cpu" else None  # estimates: CPU only
    # The other committed profiles' groups rate the experiments of their batch size and
    # networks that this profile has not run yet (the bridge's batch-256 points, say).
    known = tuple(row for profile, suite in progress.book_suites(registry).items()
                  if profile != args.profile and model
                  for row in progress.suite_progress(
                      [name for name in suite if name in registry.names], profile, registry))
    groups = [dataclasses.replace(g, busy=trials_being_run(
        store.locks_folder(registry.resolve(g.name, args.profile)), g.trials))
        for g in plan.plan(rows, size, model, devices, known)]
    where = f"this CPU ({model}, {devices} devices)" if model else f"this {device.device_kind}"
    print(f"{args.profile}: {len(groups)} group(s) of up to {size} trials to run on {where}")
    for i, group in enumerate(groups, 1):
        print(f"{i:>3}. {plan.describe(group, args.profile)}")
    if args.hours is not None:
        fit = plan.fitting(groups, args.hours * 3600)
        numbers = ", ".join(str(groups.index(g) + 1) for g in fit) or "none"
        print(f"within {args.hours:g} h: {len(fit)} group(s) ({numbers}), about "
              f"{sum(g.planned_seconds for g in fit) / 3600:.1f} h as planned")
    if not args.run:
        return 0
    deadline = None if args.hours is None else time.time() + args.hours * 3600
    pace = plan.Pace()
    for group in groups:
        if group.busy:
            continue  # another run has it
        seconds = pace.seconds(group)
        trials = format_trials(group.trials)
        if deadline is not None and (seconds is None or time.time() + seconds > deadline):
            left = max(0.0, deadline - time.time()) / 60
            print(f"stopped before {group.name} trials {trials}: "
                  + ("its time is unknown" if seconds is None
                     else f"about {seconds / 60:.0f} min "
                          + ("at this run's pace" if pace.ratios else "as planned")
                          + f", {left:.0f} min left"))
            break
        jobs.submit([group.name], args.profile, "inline", None, registry, trials)
        record = _stored_group(registry.resolve(group.name, args.profile), group.trials)
        ratio = None if record is None else pace.observe(group, record)
        if ratio is not None:
            print(f"{group.name} trials {trials}: {record['wall_time_s'] / 60:.0f} min against "
                  f"an estimate of {group.seconds / 60:.0f} (x{ratio:.2f}); the groups after "
                  f"it are priced at x{pace.factor:.2f}, the slowest ratio of this run")
    print(progress.summary_line(progress.suite_progress(names, args.profile, registry),
                                args.profile, known))
    return 0


def _stored_group(experiment, trials) -> dict | None:
    """The stored record of the group that ran exactly `trials` of `experiment` (its
    manifest's last such entry), or None."""
    from ddpg.experiments import store

    result = store.inspect(experiment).result
    groups = [] if result is None else result.groups
    return next((g for g in reversed(groups) if tuple(g.get("trials") or ()) == tuple(trials)),
                None)


def _ordered_names(patterns, registry) -> list[str]:
    """The declared experiments that the names or shell patterns match, in the patterns'
    order (each pattern's matches in the declared order), each once."""
    names = []
    for pattern in patterns:
        matched = [n for n in registry.names if fnmatch.fnmatchcase(n, pattern)]
        if not matched:
            raise ValueError(f"names: no declared experiment matches {pattern!r}; "
                             f"declared: {', '.join(registry.names)}")
        names += [n for n in matched if n not in names]
    return names


def _selection(args, registry) -> tuple[list[str] | None, list[str] | None]:
    """The profiles and experiment names that --profile and the name patterns select
    (None: all)."""
    if args.profile and args.profile not in registry.profiles:
        raise ValueError(f"--profile: unknown {args.profile!r}; allowed: {', '.join(registry.profiles)}")
    names = None
    if args.names:
        names = [n for n in registry.names if any(fnmatch.fnmatchcase(n, p) for p in args.names)]
        if not names:
            raise ValueError(f"names: no declared experiment matches {' '.join(args.names)}; "
                             f"declared: {', '.join(registry.names)}")
    return ([args.profile] if args.profile else None), names


def compact_command(args) -> int:
    from ddpg.experiments import scoring, store
    from ddpg.experiments.registry import load_registry

    registry = load_registry(args.experiments)
    profiles, names = _selection(args, registry)
    damaged = []
    for profile in profiles or list(registry.profiles):
        for name in names or registry.names:
            experiment = registry.resolve(name, profile)
            folder = store.result_folder(profile, name)
            before = _folder_bytes(folder)
            try:
                if store.rewrite(experiment, score=scoring.with_native_scores) is None:
                    continue
            except DamagedResult as damage:
                # One damaged result (left as it is) does not stop the others.
                print(f"{name} [{profile}]: not compacted: {damage}", file=sys.stderr)
                damaged.append(f"{name} [{profile}]")
                continue
            print(f"{name} [{profile}]: {before / 1e6:.2f} MB -> {_folder_bytes(folder) / 1e6:.2f} MB")
    if damaged:
        print(f"compact: {len(damaged)} damaged result(s) left as they are: {', '.join(damaged)}",
              file=sys.stderr)
        return 1
    return 0


def _folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in Path(folder).glob("*") if p.is_file())


def cancel_command(args) -> int:
    from ddpg.experiments import jobs
    from ddpg.experiments.registry import load_registry

    print(jobs.cancel(args.name, args.profile, load_registry(args.experiments)))
    return 0


def resolve_train(args):
    """Build and validate every config from the arguments; raises ValueError."""
    cls = config_lib.config_class(args.algorithm)
    agent_fields = cli_fields.given_fields(args, "agent")
    cli_fields.check_owner(agent_fields, cls)
    overrides = {**_key_values(args.overrides, "--set"), **agent_fields}
    agent_config = config_lib.with_overrides(cls(), overrides)
    task_fields = {k: _parse_field(TaskConfig, k, v)
                   for k, v in cli_fields.given_fields(args, "task").items()}
    task = TaskConfig(reward_params=_numbers(_key_values(args.reward_param, "--reward-param"),
                                             "--reward-param"), **task_fields)
    run_fields = cli_fields.given_fields(args, "run")
    if "total_steps" not in run_fields:
        raise ValueError("total_steps: required (--total-steps or --steps)")
    if "seeds" in run_fields:
        run_fields["seeds"] = tuple(_parse_field(RunConfig, "seeds", s) for s in run_fields["seeds"])
    run = RunConfig(**{k: v if k == "seeds" else _parse_field(RunConfig, k, v)
                       for k, v in run_fields.items()})
    run.validate(task.episode_length)
    if outputs.is_complete(args.out) and not args.overwrite:
        raise ValueError(f"--out: {args.out} already holds a complete run; "
                         "pass --overwrite to replace it")
    return agent_config, task, run


def _parse_field(cls, name, value):
    """A command-line string as the field's type (an element's type for a tuple)."""
    kind = config_lib.type_hints(cls)[name]
    if kind == tuple[int, ...] and name == "seeds":
        kind = int
    return config_lib.parse_value(name, kind, value)


def train_command(args) -> int:
    from ddpg.training.train import timed_train

    agent_config, task, run = resolve_train(args)
    started = manifest.now()
    result, wall = timed_train(agent_config, task, run, show_progress=not args.no_progress)
    config = {"algorithm": args.algorithm, "agent": config_lib.to_dict(agent_config),
              "task": task.to_dict(), "run": run.to_dict()}
    info = manifest.run_record("python -m ddpg " + " ".join(sys.argv[1:]), started, wall)
    folder = outputs.write_run(args.out, config, result, info)
    mean_final = result.test_returns[:, -1].mean()
    print(f"wrote {folder}: final test return {mean_final:.1f} (mean over seeds), {wall:.0f} s")
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        commands = {"train": train_command, "run": run_command, "merge": merge_command,
                    "analyse": analyse_command, "compact": compact_command,
                    "status": status_command, "plan": plan_command, "cancel": cancel_command}
        return commands[args.command](args)
    except (ValueError, DamagedResult, RunInProgress, outputs.StorageFull) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
