"""The recorded training throughput (benchmarks/results/throughput_<platform>_<model>.json,
one per processor, written by benchmarks/throughput.py): the one reader for the run
estimate, the book and benchmarks/RESULTS.md.

Hosts of one platform differ by factors of two to four here, so each processor model keeps
its own record: a benchmark run on one never replaces another's figures."""
from __future__ import annotations

import json
import re
from pathlib import Path

from ddpg.paths import REPO_ROOT
from ddpg.store import processor_model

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
    return [r for r in records().values() if (r.get("device") or {}).get("platform") == platform]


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
