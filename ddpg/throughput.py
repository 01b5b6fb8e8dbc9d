"""The recorded training throughput (benchmarks/results/throughput_<platform>.json, written
by benchmarks/throughput.py): the one reader for the run estimate, the book and
benchmarks/RESULTS.md."""
from __future__ import annotations

import json
from pathlib import Path

from ddpg.paths import REPO_ROOT

RESULTS = REPO_ROOT / "benchmarks" / "results"


def record_path(platform: str) -> Path:
    return RESULTS / f"throughput_{platform}.json"


def records() -> dict[str, dict]:
    """platform -> its record, for every platform recorded (unreadable files left out)."""
    out = {}
    for path in sorted(RESULTS.glob("throughput_*.json")):
        try:
            out[path.stem.removeprefix("throughput_")] = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
    return out


def record(platform: str) -> dict | None:
    try:
        return json.loads(record_path(platform).read_text())
    except (OSError, ValueError):
        return None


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
