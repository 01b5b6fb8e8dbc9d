"""Render benchmarks/RESULTS.md from the recorded JSON files in benchmarks/results/.

No figure in RESULTS.md is typed: each comes from a file that a benchmark wrote, with
its device, date, commit and command.

    python benchmarks/write_results.py
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from ddpg.experiments import throughput  # noqa: E402  (the one reader of the throughput records)

SB3_REFERENCE = """Compare with stable-baselines3's own figures at the same settings, quoted (not
measured here) in the docstring of `benchmarks/crosscheck_sb3_defaults.py`: there, two of
three seeds were near 500 after 25k steps and the third sat on the known plateau of a cart
pinned at a rail. "About as fast" means most seeds well above 400 by 50k steps. Wall times
here are not speed figures: other work shared the two cores."""


def crosscheck_section(summary: dict) -> str:
    lines = ["## Cross-check: our DDPG at stable-baselines3's DDPG defaults",
             "",
             "dm_control cartpole swing-up (its own reward and 5-d observation), test return of "
             "the deterministic policy (2 episodes, at most 1000).",
             "",
             "| seed | " + " | ".join(f"{s // 1000}k" for s in summary["records"][0]["eval_steps"])
             + " | wall time |",
             "|---|" + "---|" * (len(summary["records"][0]["eval_steps"]) + 1)]
    for record in summary["records"]:
        cells = " | ".join(f"{v:.0f}" for v in record["test_returns"])
        lines.append(f"| {record['seed']} | {cells} | {record['wall_time_s']:.0f} s |")
    device = summary["device"]
    lines += ["", f"Device: {device['platform']} ({device['cpu']}, {device['cpu_count']} cores); "
              f"finished {summary['finished']}; commit {summary['git_commit']}; "
              f"command `{summary['command']}`.", "", SB3_REFERENCE, ""]
    return "\n".join(lines)


def products_text(shapes) -> str:
    """'one update's 10 large matrix products (32x400 by 400x300 twice, ...)'."""
    counts = {}
    for m, k, n in shapes:
        counts[(m, k, n)] = counts.get((m, k, n), 0) + 1
    times = {1: "", 2: " twice"}
    parts = [f"{m}x{k} by {k}x{n}{times.get(c, f' {c} times')}" for (m, k, n), c in counts.items()]
    return f"one update's {len(shapes)} large matrix products ({', '.join(parts)})"


def throughput_section(record: dict) -> str:
    device = record["device"]
    peer = record["figures_steps_per_s"].get("peer_stable_baselines3")
    lines = [f"## Training throughput after the warm-up ({device['platform']})", "",
             "Table 4.1's DDPG on the thesis's task, one update per environment step "
             f"(`benchmarks/throughput.py`, {record['steps']} timed steps; each fast-path row "
             "is the best of consecutive rounds of that many steps, and the rounds column "
             "their range, since this machine's speed drifts from minute to minute).", "",
             "| path | steps/s | rounds | of the FLOP bound | vs the peer | seeds laid out as |",
             "|---|---|---|---|---|---|"]
    layouts = record.get("layouts", {})
    rounds = record.get("fast_path_rounds_steps_per_s", {})
    for name, rate in record["figures_steps_per_s"].items():
        vs = f"{rate / peer:.1f}x" if peer else "peer not run"
        spread = f"{min(rounds[name]):.0f}-{max(rounds[name]):.0f}" if name in rounds else "one"
        lines.append(f"| {name} | {rate:.0f} | {spread} "
                     f"| {100 * rate / record['bound_updates_per_s']:.0f}% "
                     f"| {vs} | {layouts.get(name, '')} |")
    lines += ["", f"FLOP bound: a {record['matmul_gflops']:.0f} GFLOP/s float32 matmul over "
              f"{record['update_mflop']:.0f} MFLOP per update = "
              f"{record['bound_updates_per_s']:.0f} updates/s. Full profile: "
              f"{record['full_profile_seed_steps']:,} seed-steps, about "
              f"{record['full_profile_estimate_h']:.1f} h at the {record['seeds']}-seed rate. "
              f"Peak memory {record['peak_memory_gib']:.2f} GiB.", ""]
    if "update_products" in record:
        env, us = record["env_step_us"], record["update_products_us"]
        lines += [f"Limits measured in the same run: {products_text(record['update_products'])}, "
                  f"one after another as in an update and nothing else, take {us:.0f} us with "
                  f"XLA's CPU kernels, so one seed can do at most {1e6 / us:.0f} steps/s "
                  f"whatever else is made free. One MJX step along an exploring trajectory "
                  f"takes {env['mjx_linesearch']:.0f} us with MJX's own line search and "
                  f"{env['early_exit']:.0f} us with the early exit "
                  f"(`tasks/mjx_linesearch.py`, bit-identical).", ""]
    lines += ["Reading the figures: one seed is one chain of dependent small matrix products, "
              "each update waiting on the last; at that size XLA's CPU matmul reaches a small "
              "fraction of the large-matrix rate, and a second core has little to take until "
              "there is a second seed. Several seeds are spread over the cores (one JAX device "
              "per core, `ddpg.training.seed_layout`), each device running its seeds one after another, "
              "which is what the fast_path_N_seeds row measures; the vmap rows are the "
              "alternatives, measured in the same run: vmapped within each device (what an "
              "accelerator gets), and all vmapped on one device (the layout before).", "",
              f"Device: {device['platform']} ({device['cpu']}, {device['cpu_count']} cores); "
              f"finished {record['finished']}; commit {record['git_commit']}; "
              f"command `{record['command']}`.", ""]
    return "\n".join(lines)


# Other processes' average use of the cores over a book build from which the build counts
# as shared: below a tenth of a core, what else ran took too little CPU to slow it much.
OTHER_WORK_CORES = 0.1


def book_build_section(record: dict) -> str:
    """The whole book's build from an empty notebook cache (`benchmarks/book_build.py`)."""
    device = record["device"]
    cores = int(device["cpu_count"])
    other = record.get("other_cores_busy")
    if other is None:
        # An older record (or no /proc/stat) has only the 1-minute load averages, which
        # count the build's own processes and lag the work before it: the figures, no verdict.
        company = (f"The 1-minute load average was {record['load_average_before']:.1f} as it "
                   f"began and {record['load_average_after']:.1f} as it ended, on {cores} "
                   "cores, the build's own work included; whether other work shared the "
                   "machine was not recorded.")
    else:
        measured = (f"{other:.2f} of its {cores} cores busy on average over the build (the "
                    "machine's busy CPU time less the build's own)")
        company = (f"Other work shared the machine: it kept {measured}, so a build alone is "
                   "faster." if other >= OTHER_WORK_CORES else
                   f"Nothing else worked beside it: other processes kept {measured}.")
    lines = [f"## The book's build from the committed results ({device['platform']})", "",
             f"`jupyter-book build book/` on the {record['profile']} profile as a fresh clone "
             "runs it: every chapter executed from an empty notebook cache, each figure "
             "loading its committed result, or running the smoke fallback where none is "
             f"committed. It took {record['seconds'] / 60:.1f} min in all and passed "
             "`scripts/check_book.py`. " + company, "",
             "| page | execution (s) |", "|---|---|"]
    pages = sorted(record["page_execution_seconds"].items(), key=lambda kv: -kv[1])
    lines += [f"| {page} | {sec:.0f} |" for page, sec in pages]
    lines += ["", "What the results held when it ran:", ""]
    for profile, held in record["results_held"].items():
        missing = held["missing"]
        lines.append(f"- {profile}: {held['complete']} of {held['experiments']} experiments "
                     f"complete, {held['trials_stored']} of {held['trials_declared']} trials"
                     + (f"; nothing stored for {', '.join(missing)}"
                        if missing else ""))
    lines += ["", f"Device: {device['platform']} ({device['cpu']}, {cores} cores); finished "
              f"{record['finished']}; commit {record['git_commit']}; command "
              f"`{record['command']}`.", ""]
    return "\n".join(lines)


def variants_section(record: dict) -> str:
    """The future work's variants beside the reference, from variant_throughput.py."""
    device = record["device"]
    reference = record["seed_steps_per_s"][record["reference"]]
    lines = [f"## Throughput of each variant beside the reference ({device['platform']}, "
             f"{device['cpu']})", "",
             f"Each declared experiment's agent with no warm-up, {record['seeds']} trials as a "
             f"production group runs them, {record['steps']} timed steps per round, rounds "
             "interleaved across the variants (`benchmarks/variant_throughput.py`). Each "
             "figure is the best of its rounds; the ratio is what the plan scales the "
             "reference's production rate by.", "",
             "| experiment | seed-steps/s | rounds | vs the reference |", "|---|---|---|---|"]
    for name, rate in record["seed_steps_per_s"].items():
        rounds = record["rounds_seed_steps_per_s"][name]
        lines.append(f"| {name} | {rate:.0f} | {min(rounds):.0f}-{max(rounds):.0f} "
                     f"| {rate / reference:.2f}x |")
    note = record.get("note")
    lines += ["", f"Finished {record['finished']}; commit {record['git_commit']}; command "
              f"`{record['command']}`." + (f" {note}" if note else ""), ""]
    return "\n".join(lines)


def replay_sampling_section(record: dict) -> str:
    """Prioritized replay's own cost per step, from replay_sampling.py."""
    device = record["device"]
    lines = [f"## Prioritized replay's cost per step ({device['platform']}, {device['cpu']})", "",
             f"Store one transition, draw {record['batch']} by priority, set their "
             f"{record['batch']} priorities, in a memory of {record['capacity']:,} "
             f"(`benchmarks/replay_sampling.py`, {record['steps']} steps in one jitted scan, "
             "best of its rounds). No network is trained. The last column says whether the "
             "state, saved as arrays and reloaded, continues bit for bit.", "",
             "| buffer | us per step | rounds | resumes bit for bit |", "|---|---|---|---|"]
    for name, figure in record["figures"].items():
        rounds = figure["rounds_us"]
        lines.append(f"| {name} | {figure['us_per_step']:.1f} | {min(rounds):.1f}-{max(rounds):.1f} "
                     f"| {'yes' if figure['resumes_bit_identical'] else 'no'} |")
    packages = record.get("packages", {})
    fbx = f"; flashbax {packages['flashbax']}" if "flashbax" in packages else ""
    lines += ["", f"Finished {record['finished']}; commit {record['git_commit']}{fbx}; command "
              f"`{record['command']}`.", ""]
    return "\n".join(lines)


def production_section() -> str:
    """The speed the committed trial groups were made at, per profile, compute shape and
    processor model, from the results' own manifests (nothing run here)."""
    from ddpg.experiments import progress

    lines = ["## Production throughput, from the committed results", "",
             "Seed-steps per second of wall time over every stored trial group of one compute "
             "shape on one processor model, read from the results' manifests "
             "(`ddpg.experiments.progress.production_rates`, the rate `python -m ddpg plan` estimates "
             "with). Training, evaluation and checkpoints are all in it, and whatever shared "
             "the machine: some groups ran beside the test suite or a book build. It is the "
             "speed the results were made at, not a benchmark.", "",
             "| profile | compute shape | processor | seed-steps/s | groups | experiments |",
             "|---|---|---|---|---|---|"]
    for profile, names in progress.book_suites().items():
        for shape, rate, made in progress.production_rates(progress.suite_progress(names, profile)):
            lines.append(f"| {profile} | {progress.shape_label(shape)} | {rate.model} "
                         f"| {rate.seed_steps_per_s:.0f} | {rate.groups} | {', '.join(made)} |")
    return "\n".join(lines + [""])


def main() -> int:
    sections = ["# Benchmark results", "",
                "Generated by `python benchmarks/write_results.py` from `benchmarks/results/*.json` and, for the production's speed, the committed results' manifests.",
                ""]
    crosscheck = HERE / "results" / "crosscheck_sb3_defaults.json"
    if crosscheck.exists():
        sections.append(crosscheck_section(json.loads(crosscheck.read_text())))
    for record in throughput.records().values():
        sections.append(throughput_section(record))
    for path in sorted((HERE / "results").glob("replay_sampling_*.json")):
        sections.append(replay_sampling_section(json.loads(path.read_text())))
    for path in sorted((HERE / "results").glob("variants_*.json")):
        sections.append(variants_section(json.loads(path.read_text())))
    for path in sorted((HERE / "results").glob("book_build_*.json")):
        sections.append(book_build_section(json.loads(path.read_text())))
    sections.append(production_section())
    (HERE / "RESULTS.md").write_text("\n".join(sections))
    return 0


if __name__ == "__main__":
    sys.exit(main())
