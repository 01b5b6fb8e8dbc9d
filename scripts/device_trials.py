"""Run as many trial groups as fit in a time budget, pack them, and merge them elsewhere.

Made for a borrowed accelerator with a hard limit per command: it runs the experiments in
the order given, one group of trials at a time, into a results folder of its own, and
skips a group that would not finish in the time left (judged from the groups already
run). After every group it packs what has finished into one archive with a
throughput record, so a command killed at its limit still leaves every finished group.

    # on the device (tried first on the CPU with the smoke profile):
    python scripts/device_trials.py --profile full --minutes 9 --out OUT baseline no_replay
    python scripts/device_trials.py --minutes 9 --out OUT --remaining   # all that is missing
    # back here:
    python scripts/device_trials.py --unpack OUT/device_trials.tar.gz   # merges the groups

A name may carry its own profile (`pilot/bridge_stock+tau_1e-3`), so one command can run
experiments of several profiles. Trials already stored (under the current config and code
version) are not run again: those in the results folder the command starts with, and
those listed in a `--stored` file, which `--list-stored FILE` writes from a checkout's
results, for a machine the results do not travel to. Each group is an ordinary trial
group (`python -m ddpg run NAME --trials A-B`), so the merge refuses anything of another
config or code version, and a trial never lands twice.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tarfile
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

ARCHIVE = "device_trials.tar.gz"
RECORD = "device_trials.json"


def parse_names(names, default_profile: str, registry) -> list[tuple[str, str]]:
    """(profile, name) for each `NAME` or `PROFILE/NAME`, in order, each once; an unknown
    profile or name raises ValueError naming the allowed ones."""
    pairs = []
    for entry in names:
        profile, _, name = entry.rpartition("/")
        profile = profile or default_profile
        registry.resolve(name, profile)  # validates both
        if (profile, name) not in pairs:
            pairs.append((profile, name))
    return pairs


def book_experiments(registry) -> list[tuple[str, str]]:
    """What the book reads, as (profile, name): the full profile's experiments first, then
    the pilot profile's (`ddpg.experiments.progress.book_suites`)."""
    from ddpg.experiments import progress

    return [(profile, name) for profile, suite in progress.book_suites(registry).items()
            for name in suite]


def stored_trials(experiment) -> set[int]:
    """The trials of this exact config and code version in the store that DDPG_RESULTS
    names now (none for a stale or damaged result)."""
    from ddpg.experiments import store

    found = store.inspect(experiment).result
    return set() if found is None else set(found.trials)


def list_stored(experiments) -> dict[str, dict]:
    """`PROFILE/NAME` -> the config hash and trials stored here, for `--stored`."""
    listing = {}
    for experiment in experiments:
        trials = stored_trials(experiment)
        if trials:
            listing[f"{experiment.profile}/{experiment.name}"] = {
                "config_hash": experiment.config_hash, "trials": sorted(trials)}
    return listing


def read_listing(path: Path) -> dict:
    try:
        listing = json.loads(Path(path).read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"--stored {path}: not a listing that --list-stored wrote ({error})") from None
    if not isinstance(listing, dict):
        raise ValueError(f"--stored {path}: not a listing that --list-stored wrote "
                         f"(a JSON object of PROFILE/NAME entries)")
    return listing


def listed_trials(listing: dict, experiment) -> set[int]:
    """The trials that a `list_stored` listing holds of this experiment, if it was made
    under the same config and code version (a listing of another one holds none)."""
    entry = listing.get(f"{experiment.profile}/{experiment.name}")
    if not entry or entry.get("config_hash") != experiment.config_hash:
        return set()
    return {int(t) for t in entry.get("trials") or ()}


def pending_groups(seeds, have, size: int) -> list[tuple[int, ...]]:
    """The seeds not in `have`, in order, cut into groups of at most `size` (`plan.chunks`,
    as `python -m ddpg plan` cuts them)."""
    from ddpg.experiments import plan

    return plan.chunks(tuple(s for s in seeds if s not in have), size)


class Estimate:
    """Seconds a group will take, from the groups run so far in this command.

    Experiments of one compute shape (`ddpg.experiments.progress.cost_shape`: algorithm, control step,
    batch size, networks) run at about one speed; how the shapes compare on a given device
    is not known before it runs them, so a shape not run yet is priced at the slowest rate
    seen, plus its compilation."""

    def __init__(self, compile_s: float):
        self.compile_s = compile_s
        self.per_seed_step: dict[tuple, float] = {}

    def seconds(self, shape: tuple, seed_steps: int) -> float | None:
        if shape in self.per_seed_step:
            return self.per_seed_step[shape] * seed_steps
        if not self.per_seed_step:
            return None  # nothing run yet: the first group always runs
        return max(self.per_seed_step.values()) * seed_steps + self.compile_s

    def observe(self, shape: tuple, seed_steps: int, wall_s: float) -> None:
        """A group's wall time. Its shape's first group pays for compilation; the rate
        kept is the best seen for the shape."""
        first = shape not in self.per_seed_step
        rate = max(wall_s - (self.compile_s if first else 0.0), 1e-9) / seed_steps
        self.per_seed_step[shape] = rate if first else min(self.per_seed_step[shape], rate)


def run(args) -> int:
    from ddpg.experiments import manifest, progress, runner
    from ddpg.experiments.trials import format_trials
    from ddpg.experiments.registry import load_registry

    registry = load_registry()
    if args.list_stored:
        listing = list_stored(registry.resolve(name, profile)
                              for profile, name in book_experiments(registry))
        Path(args.list_stored).write_text(
            "{\n" + ",\n".join(f" {json.dumps(key)}: {json.dumps(value)}"
                               for key, value in listing.items()) + "\n}\n")
        print(f"listed the stored trials of {len(listing)} experiments in {args.list_stored}")
        return 0
    pairs = parse_names(args.names, args.profile, registry)  # validate all first
    if args.remaining:
        pairs += [p for p in book_experiments(registry) if p not in pairs]
    listing = read_listing(args.stored) if args.stored else {}
    experiments = [registry.resolve(name, profile) for profile, name in pairs]
    # What is stored already, read before the results go elsewhere.
    here = {(e.profile, e.name): stored_trials(e) | listed_trials(listing, e)
            for e in experiments}
    experiments = [e for e in experiments
                   if not set(e.run.seeds) <= here[(e.profile, e.name)]]
    print("to run: " + (", ".join(f"{e.profile}/{e.name}" for e in experiments) or "nothing"))
    if args.dry_run:
        for e in experiments:
            for group in pending_groups(e.run.seeds, here[(e.profile, e.name)], args.group_size):
                print(f"would run {e.profile}/{e.name} trials {format_trials(group)}: "
                      f"{len(group) * e.run.total_steps:,} seed-steps")
        return 0
    out = Path(args.out).resolve()
    os.environ["DDPG_RESULTS"] = str(out / "results")
    deadline = time.monotonic() + 60 * args.minutes
    estimate, log = Estimate(args.compile_s), []
    for experiment in experiments:
        have = here[(experiment.profile, experiment.name)] | stored_trials(experiment)
        shape = progress.cost_shape(experiment)
        for group in pending_groups(experiment.run.seeds, have, args.group_size):
            seed_steps = len(group) * experiment.run.total_steps
            left = deadline - time.monotonic()
            expected = estimate.seconds(shape, seed_steps)
            if expected is not None and expected > left:
                # A later experiment's groups may be shorter (a pilot's 200k steps).
                print(f"skip: {experiment.name} [{experiment.profile}] trials "
                      f"{format_trials(group)} would take about {expected:.0f} s, "
                      f"{left:.0f} s are left")
                break
            start = time.monotonic()
            runner.run_experiment(experiment, trials=group, show_progress=False,
                                  checkpoint_interval_s=args.checkpoint_s)
            wall = time.monotonic() - start
            estimate.observe(shape, seed_steps, wall)
            log.append({"experiment": experiment.name, "profile": experiment.profile,
                        "trials": list(group), "steps": experiment.run.total_steps,
                        "wall_time_s": round(wall, 1),
                        "seed_steps_per_s": round(seed_steps / wall, 1)})
            print(f"done {experiment.name} [{experiment.profile}] trials "
                  f"{format_trials(group)} in {wall:.0f} s "
                  f"({seed_steps / wall:,.0f} seed-steps/s)", flush=True)
            pack(args.pack_to or out, out, log, manifest)
    print(f"nothing left to run; {len(log)} groups packed")
    return 0


def pack(to: Path, out: Path, log: list, manifest) -> None:
    """One archive of the finished results (checksummed manifests inside) and a record of
    the throughput each group reached on this device, each replaced whole (written aside,
    then renamed), so that a kill mid-pack leaves the previous archive."""
    record = {"device": manifest.device_description(), "git_commit": manifest.git_commit(),
              "packages": manifest.package_versions(), "finished": manifest.now(),
              "groups": log}
    to.mkdir(parents=True, exist_ok=True)
    partial = to / (RECORD + ".partial")
    partial.write_text(json.dumps(record, indent=2))
    os.replace(partial, to / RECORD)
    partial = to / (ARCHIVE + ".partial")
    with tarfile.open(partial, "w:gz") as tar:
        results = out / "results"
        for folder in sorted(results.glob("*/*")) if results.exists() else []:
            if folder.parent.name != ".work" and (folder / "manifest.json").exists():
                tar.add(folder, arcname=str(folder.relative_to(results)))
    os.replace(partial, to / ARCHIVE)


def unpack(args) -> int:
    """Merge the packed groups into this checkout's store (python -m ddpg merge)."""
    from ddpg.cli import main as cli

    with tempfile.TemporaryDirectory() as tmp:
        with tarfile.open(args.unpack, "r:gz") as tar:
            tar.extractall(tmp, filter="data")
        return cli.main(["merge", tmp])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("names", nargs="*",
                        help="experiments (NAME or PROFILE/NAME), in the order to run them")
    parser.add_argument("--profile", default="full", help="the profile of a NAME without one")
    parser.add_argument("--remaining", action="store_true",
                        help="then every experiment of the book's full and pilot suites with "
                             "trials missing here, in that order")
    parser.add_argument("--minutes", type=float, default=9.0,
                        help="skip a group that would end after this many minutes")
    parser.add_argument("--group-size", type=int, default=10, help="trials per group")
    parser.add_argument("--compile-s", type=float, default=60.0,
                        help="seconds a group spends compiling, for the estimate")
    parser.add_argument("--out", type=Path, default=None, help="where the results go (and the archive, without --pack-to)")
    parser.add_argument("--pack-to", type=Path, default=None,
                        help="where the archive and its record go (default: --out)")
    parser.add_argument("--stored", type=Path, default=None,
                        help="a --list-stored file: trials stored elsewhere, not to run again")
    parser.add_argument("--list-stored", type=Path, default=None,
                        help="write the book's experiments' stored trials here, and stop")
    parser.add_argument("--checkpoint-s", type=float, default=60.0,
                        help="seconds between checkpoints: a command killed at its limit and "
                             "run again on the same machine resumes from the last one")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the groups it would run, and stop")
    parser.add_argument("--unpack", type=Path, default=None, help="an archive to merge here")
    args = parser.parse_args(argv)
    if args.unpack:
        return unpack(args)
    if args.list_stored:
        return run(args)
    if not (args.names or args.remaining) or (args.out is None and not args.dry_run):
        parser.error("give experiment names or --remaining, and --out (or --unpack ARCHIVE)")
    if args.group_size < 1:
        parser.error(f"--group-size: must be a whole number >= 1, got {args.group_size}")
    try:
        return run(args)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
