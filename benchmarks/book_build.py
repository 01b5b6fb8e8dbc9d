"""How long the whole book takes to build from the committed results, as a fresh clone
builds it: every chapter executed from an empty notebook cache, each figure loading its
committed result and, where its profile holds none, running the fallback the chapter
names (the smoke profile, a minute or so per experiment).

    python benchmarks/book_build.py [--record]

It prints the build's wall time, each page's execution time (jupyter-cache's own
record) and what the results held when it ran; with --record it writes
benchmarks/results/book_build_<platform>.json, which benchmarks/write_results.py renders.
A build beside other work is slower, and the record says how much other work there was:
the machine's busy core-seconds over the build (Linux's /proc/stat) less the build's own
(its processes' CPU time), per second of the build. The measure errs toward "shared": a
process of the build that nobody waits for, or, in a container whose /proc/stat is the
host's, another container's work, counts as other work. The build must pass
`scripts/check_book.py`, or nothing is recorded.
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
from ddpg.experiments import manifest, progress  # noqa: E402
from ddpg.book.results import DEFAULT_PROFILE, PROFILE_ENV  # noqa: E402
from ddpg.experiments.manifest import device_label  # noqa: E402
from ddpg.experiments.store import write_json_atomic  # noqa: E402


def suites_held() -> dict[str, dict]:
    """Per profile the book reads: experiments complete of those it reads, and trials
    stored of those declared (nothing is run: the stores are only inspected)."""
    held = {}
    for profile, names in progress.book_suites().items():
        rows = progress.suite_progress(names, profile)
        held[profile] = {"experiments": len(rows),
                         "complete": sum(r.complete for r in rows),
                         "trials_stored": sum(r.trials_stored for r in rows),
                         "trials_declared": sum(r.trials_declared for r in rows),
                         "missing": [r.name for r in rows if r.trials_stored == 0]}
    return held


def page_seconds(cache_dir: Path) -> dict[str, float]:
    """Each executed page's execution time, from the build's jupyter-cache records."""
    from jupyter_cache import get_cache

    pages = {}
    for record in get_cache(str(cache_dir)).list_cache_records():
        seconds = record.data.get("execution_seconds")
        if seconds is not None:
            pages[Path(record.uri).stem] = float(seconds)
    return dict(sorted(pages.items(), key=lambda kv: -kv[1]))


def committed_results(into: Path) -> Path:
    """A results folder holding what a fresh clone has: each profile folder that git
    tracks, linked, and nothing else, so that the fallbacks (smoke results, never
    committed) run during the build as they would there instead of loading from here."""
    tracked = subprocess.run(["git", "ls-files", "results"], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.split()
    into.mkdir()
    for profile in sorted({Path(p).parts[1] for p in tracked if len(Path(p).parts) > 2}):
        (into / profile).symlink_to(ROOT / "results" / profile, target_is_directory=True)
    return into


def machine_busy_seconds() -> float | None:
    """Core-seconds the machine's cores have spent busy since boot, every process's: user,
    nice, system and interrupts of /proc/stat's first line (not idle, I/O wait, or time a
    hypervisor gave to other machines); None where there is no /proc/stat."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
    except OSError:
        return None
    if not fields or fields[0] != "cpu":
        return None
    ticks = [int(f) for f in fields[1:]]
    user, nice, system, _idle, _iowait, irq, softirq = (ticks + [0] * 7)[:7]
    return (user + nice + system + irq + softirq) / os.sysconf("SC_CLK_TCK")


def own_busy_seconds() -> float:
    """CPU time of this process's finished children and theirs (the build, its notebook
    kernels), in core-seconds."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def other_cores_busy(machine: tuple[float | None, float | None], own: tuple[float, float],
                     seconds: float) -> float | None:
    """How many cores other work kept busy, on average over `seconds` of wall time: the
    machine's busy core-seconds (before, after) less the build's own (before, after);
    None where the machine's are not known."""
    if machine[0] is None or machine[1] is None or seconds <= 0:
        return None
    other = (machine[1] - machine[0]) - (own[1] - own[0])
    return max(other, 0.0) / seconds


def build(out: Path, profile: str) -> tuple[float, int, float | None]:
    """Build the book into `out` (a fresh cache there) and check it: (seconds, check's rc,
    cores other work kept busy meanwhile, `other_cores_busy`)."""
    env = dict(os.environ, **{PROFILE_ENV: profile,
                              "DDPG_RESULTS": str(committed_results(out / "results"))})
    bin_dir = Path(sys.executable).parent
    log = out / "build.log"
    machine, own = machine_busy_seconds(), own_busy_seconds()
    started = time.perf_counter()
    with open(log, "w") as f:
        rc = subprocess.run([str(bin_dir / "jupyter-book"), "build", str(ROOT / "book"),
                             "--path-output", str(out)], stdout=f, stderr=subprocess.STDOUT,
                            env=env, cwd=ROOT).returncode
    seconds = time.perf_counter() - started
    other = other_cores_busy((machine, machine_busy_seconds()), (own, own_busy_seconds()),
                             seconds)
    if rc:
        print(log.read_text()[-3000:])
        raise SystemExit(f"the book build failed (exit {rc}); nothing recorded")
    check = subprocess.run([sys.executable, str(ROOT / "scripts" / "check_book.py"),
                            str(out / "_build" / "html"), "--log", str(log)], env=env, cwd=ROOT)
    return seconds, check.returncode, other


def command() -> str:
    """How it was run, with the script named from the repository's root."""
    script = Path(sys.argv[0]).resolve()
    named = script.relative_to(ROOT) if script.is_relative_to(ROOT) else Path(script.name)
    return " ".join(["python", str(named), *sys.argv[1:]])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--record", action="store_true",
                        help="write benchmarks/results/book_build_<platform>.json")
    args = parser.parse_args(argv)
    profile = os.environ.get(PROFILE_ENV, DEFAULT_PROFILE)
    started, commit = manifest.now(), manifest.git_commit()
    held = suites_held()
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="book_build_") as tmp:
        seconds, check_rc, other = build(Path(tmp), profile)
        pages = page_seconds(Path(tmp) / "_build" / ".jupyter_cache")
    load_after = os.getloadavg()
    print(f"device: {device_label(manifest.device_description())}")
    print(f"book ({profile} profile): {seconds / 60:.1f} min in all; load average "
          f"{load_before[0]:.1f} before, {load_after[0]:.1f} after"
          + ("" if other is None else f"; other work kept {other:.2f} cores busy meanwhile"))
    for name, s in pages.items():
        print(f"  {name:>16}: {s:7.1f} s")
    for p, h in held.items():
        print(f"  results, {p}: {h['complete']} of {h['experiments']} experiments complete, "
              f"{h['trials_stored']} of {h['trials_declared']} trials"
              + (f"; none stored for {', '.join(h['missing'])}" if h["missing"] else ""))
    if check_rc:
        print("scripts/check_book.py found problems: nothing recorded")
        return 1
    if args.record:
        device = manifest.device_description()
        write_json_atomic(HERE / "results" / f"book_build_{device['platform']}.json", {
            "profile": profile, "seconds": seconds, "page_execution_seconds": pages,
            "results_held": held, "load_average_before": load_before[0],
            "load_average_after": load_after[0], "other_cores_busy": other,
            "device": device, "git_commit": commit,
            "started": started, "finished": manifest.now(), "command": command()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
