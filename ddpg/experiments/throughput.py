"""The recorded training throughput (benchmarks/results/throughput_<platform>_<model>.json,
one per processor, written by benchmarks/throughput.py): the one reader for the run
estimate (`estimate_seconds`, which `run_or_load` weighs against the time allowed here),
the book and benchmarks/RESULTS.md.

Hosts of one platform differ by factors of two to four here, so each processor model keeps
its own record: a benchmark run on one never replaces another's figures."""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

from ddpg.experiments import manifest
from ddpg.experiments.manifest import processor_model, processor_platform
from ddpg.experiments.registry import REPO_ROOT

RESULTS = REPO_ROOT / "benchmarks" / "results"


def record_path(device: dict) -> Path:
    """Where the record of a benchmark run on `device` (`manifest.device_description`)
    goes: its platform, and its processor model as lower-case words joined by dashes."""
    model = re.sub(r"[^a-z0-9]+", "-", (processor_model(device) or "unknown").lower()).strip("-")
    return RESULTS / f"throughput_{device['platform']}_{model or 'unknown'}.json"


def records() -> dict[str, dict]:
    """File stem -> its record, for every record (unreadable files left out)."""
    out = {}
    for path in sorted(RESULTS.glob("throughput_*.json")):
        try:
            out[path.stem] = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
    return out


def _of_platform(platform: str) -> list[dict]:
    return [r for r in records().values() if processor_platform(r.get("device")) == platform]


def record(platform: str, model: str | None = None) -> dict | None:
    """A record of `platform`: the newest of `model` where one is recorded; with no model
    named, the newest of the platform; with a model named that has none, the slowest of
    the platform (`best_fast_path_rate`), so that an estimate for a processor never
    measured is not a hopeful one. None where the platform has no record."""
    mine = _of_platform(platform)
    if model is not None:
        same = [r for r in mine if processor_model(r.get("device")) == model]
        if same:
            return max(same, key=lambda r: r.get("finished") or "")
        return min(mine, key=lambda r: best_fast_path_rate(r) or 0.0, default=None)
    return max(mine, key=lambda r: r.get("finished") or "", default=None)


def fastest(platform: str) -> dict | None:
    """The record of `platform` whose best fast-path figure is the highest (None: none)."""
    mine = _of_platform(platform)
    return max(mine, key=lambda r: best_fast_path_rate(r) or 0.0, default=None)


def learning_rate(rec: dict | None, seeds: int) -> float | None:
    """Seed-steps per second after the warm-up, as recorded: the one-seed figure for one
    seed, else the best of the several-seed layouts."""
    if not rec:
        return None
    figures = rec.get("figures_steps_per_s") or {}
    many = [v for k, v in figures.items() if k.startswith("fast_path_") and k.endswith("_seeds")]
    rate = figures.get("fast_path_1_seed") if seeds == 1 or not many else max(many)
    return rate or None


def best_fast_path_rate(rec: dict | None) -> float | None:
    """The fastest recorded fast-path figure (seed-steps per second over the machine)."""
    figures = (rec or {}).get("figures_steps_per_s") or {}
    rates = [v for k, v in figures.items() if k.startswith("fast_path")]
    return max(rates) if rates else None


# Costs of the fast path when no benchmark has been recorded for this platform.
_COMPILE_S = 60.0
_WARMUP_STEP_S = 0.0004      # per seed
_LEARNING_STEP_S = 0.0025    # per seed, batch 32, 400-300 networks


def _recorded_learning_step_s(seeds: int) -> float | None:
    """Seconds per seed-step after the warm-up, from the throughput benchmark recorded for
    this platform and processor (`record`: the slowest of the platform
    where this processor has none), if there is one."""
    device = manifest.device_description()
    rec = record(device["platform"], processor_model(device))
    rate = learning_rate(rec, seeds)
    return 1.0 / rate if rate else None


def estimate_seconds(experiment) -> float:
    """About how long the experiment takes on the fast path here: compilation, the
    warm-up, and the learning steps at the recorded benchmark rate (or rough defaults)."""
    run, agent = experiment.run, experiment.agent
    warm = min(run.total_steps, agent.warmup_steps)
    learn = run.total_steps - warm
    seeds = len(run.seeds)
    learning_step_s = _recorded_learning_step_s(seeds) or _LEARNING_STEP_S
    batch_factor = max(1.0, agent.batch_size / 32)
    return _COMPILE_S + seeds * (warm * _WARMUP_STEP_S + learn * learning_step_s * batch_factor)


def max_run_seconds() -> float:
    return 60.0 * float(os.environ.get("DDPG_MAX_RUN_MINUTES", "15"))


def format_duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} seconds"
    if seconds < 7200:
        return f"{seconds / 60:.0f} minutes"
    return f"{seconds / 3600:.1f} hours"


def variant_ratio(name: str, model: str | None) -> tuple[float, str] | None:
    """How fast experiment `name`'s agent trains against the reference's on a processor of
    `model`, as benchmarks/variant_throughput.py measured the two side by side
    (benchmarks/results/variants_<platform>_<model>.json, the newest of that model), and
    the reference's name. None where no such record names it."""
    found = []
    for path in RESULTS.glob("variants_*.json"):
        try:
            rec = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if processor_model(rec.get("device")) == model and name in rec.get("seed_steps_per_s", {}):
            found.append(rec)
    if not found:
        return None
    rec = max(found, key=lambda r: r.get("finished") or "")
    rates = rec["seed_steps_per_s"]
    return rates[name] / rates[rec["reference"]], rec["reference"]
