"""Run as many trial groups as fit in a time budget, pack them, and merge them elsewhere.

Made for a borrowed accelerator with a hard limit per command: it runs the experiments in
the order given, one group of trials at a time, into a results folder of its own, and
stops before a group that would not finish in the time left (judged from the groups
already run). Then it packs what finished into one archive with a throughput record.

    # on the device (tried first on the CPU with the smoke profile):
    python scripts/device_trials.py --profile full --minutes 9 --out OUT baseline no_replay
    # back here:
    python scripts/device_trials.py --unpack OUT/device_trials.tar.gz   # merges the groups

Each group is an ordinary trial group (`python -m ddpg run NAME --trials A-B`), so the
merge refuses anything of another config or code version, and a trial never lands twice.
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


def _groups(seeds: tuple[int, ...], size: int) -> list[tuple[int, ...]]:
    return [tuple(seeds[i:i + size]) for i in range(0, len(seeds), size)]


def run(args) -> int:
    out = Path(args.out).resolve()
    os.environ["DDPG_RESULTS"] = str(out / "results")
    from ddpg import manifest, runner, store
    from ddpg.registry import load_registry

    registry = load_registry()
    experiments = [registry.resolve(n, args.profile) for n in args.names]  # validate all first
    deadline = time.monotonic() + 60 * args.minutes
    log, per_seed_step = [], None  # seconds per seed-step, from the groups run so far
    for experiment in experiments:
        stored = store.load(experiment)
        have = set(stored.trials) if stored else set()
        for group in _groups(tuple(experiment.run.seeds), args.group_size):
            group = tuple(t for t in group if t not in have)
            if not group:
                continue
            seed_steps = len(group) * experiment.run.total_steps
            left = deadline - time.monotonic()
            expected = None if per_seed_step is None else per_seed_step * seed_steps + args.compile_s
            if expected is not None and expected > left:
                print(f"stop: {experiment.name} trials {store.format_trials(group)} would take "
                      f"about {expected:.0f} s, {left:.0f} s are left")
                return _pack(out, log, manifest)
            start = time.monotonic()
            runner.run_experiment(experiment, trials=group, show_progress=False)
            wall = time.monotonic() - start
            # The first group pays for compilation; the estimate keeps the best rate seen.
            rate = max(wall - args.compile_s, 1e-9) / seed_steps
            per_seed_step = rate if per_seed_step is None else min(per_seed_step, rate)
            log.append({"experiment": experiment.name, "profile": experiment.profile,
                        "trials": list(group), "steps": experiment.run.total_steps,
                        "wall_time_s": round(wall, 1),
                        "seed_steps_per_s": round(seed_steps / wall, 1)})
            print(f"done {experiment.name} trials {store.format_trials(group)} in {wall:.0f} s "
                  f"({seed_steps / wall:,.0f} seed-steps/s)", flush=True)
    return _pack(out, log, manifest)


def _pack(out: Path, log: list, manifest) -> int:
    """One archive of the finished results (checksummed manifests inside) and a record of
    the throughput each group reached on this device."""
    record = {"device": manifest.device_description(), "git_commit": manifest.git_commit(),
              "packages": manifest.package_versions(), "finished": manifest.now(),
              "groups": log}
    (out / "device_trials.json").write_text(json.dumps(record, indent=2))
    with tarfile.open(out / "device_trials.tar.gz", "w:gz") as tar:
        results = out / "results"
        for folder in sorted(results.glob("*/*")) if results.exists() else []:
            if folder.parent.name != ".work" and (folder / "manifest.json").exists():
                tar.add(folder, arcname=str(folder.relative_to(results)))
    print(f"packed {len(log)} groups into {out / 'device_trials.tar.gz'}")
    return 0


def unpack(args) -> int:
    """Merge the packed groups into this checkout's store (python -m ddpg merge)."""
    from ddpg import cli

    with tempfile.TemporaryDirectory() as tmp:
        with tarfile.open(args.unpack, "r:gz") as tar:
            tar.extractall(tmp, filter="data")
        return cli.main(["merge", tmp])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("names", nargs="*", help="experiments, in the order to run them")
    parser.add_argument("--profile", default="full")
    parser.add_argument("--minutes", type=float, default=9.0,
                        help="stop before a group that would end after this many minutes")
    parser.add_argument("--group-size", type=int, default=10, help="trials per group")
    parser.add_argument("--compile-s", type=float, default=60.0,
                        help="seconds a group spends compiling, for the estimate")
    parser.add_argument("--out", type=Path, default=None, help="where the results and the archive go")
    parser.add_argument("--unpack", type=Path, default=None, help="an archive to merge here")
    args = parser.parse_args(argv)
    if args.unpack:
        return unpack(args)
    if not args.names or args.out is None:
        parser.error("give experiment names and --out (or --unpack ARCHIVE)")
    try:
        return run(args)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
