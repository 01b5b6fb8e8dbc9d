"""Training throughput of each future-work variant beside the reference's, in one run.

Each variant is its declared experiment's agent (experiments.yaml, the full profile) with
the warm-up set to 0, so that every timed step updates; the task is the experiments'
own. All run the fast path as a production group does: two trials, one per core. The
rounds are interleaved (reference, variant, reference, ...), so that a load on the
machine falls on all of them alike, and each figure is the best of its rounds. Prints
each rate and its ratio to the reference; records them in
benchmarks/results/variants_<platform>_<model>.json, which write_results.py renders.

    python benchmarks/variant_throughput.py [--steps 2000] [--rounds 3] [--note TEXT]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from ddpg.experiments import manifest, throughput
from ddpg.experiments.registry import load_registry
from ddpg.experiments.store import write_json_atomic
from ddpg.training.mjx_loop import make_functions
from ddpg.training.run_config import RunConfig
from ddpg.training.seed_layout import seed_keys, seed_layout
from ddpg.training.train import make_agent
from tasks.cartpole_mjx import CartPoleMJX

REFERENCE = "baseline"
VARIANTS = ("weight_norm", "layer_norm", "prioritized_replay", "shared_phi",
            "shared_phi_model_value", "baseline_freed")
SEEDS = 2  # a production group: two trials, one per core


def record_path(device: dict):
    return throughput.record_path(device).with_name(
        throughput.record_path(device).name.replace("throughput_", "variants_", 1))


def compiled_chunk(name: str, steps: int):
    """(run one timed chunk, seconds) for experiment `name`'s agent with no warm-up."""
    experiment = load_registry().resolve(name, "full")
    config = dataclasses.replace(experiment.agent, warmup_steps=0)
    task = experiment.task
    env = CartPoleMJX(task)
    run = RunConfig(total_steps=steps, seeds=tuple(range(SEEDS)), eval_every=steps)
    layout = seed_layout(SEEDS)
    init, chunk, _ = make_functions(make_agent(config, task), env, run, layout)
    keys = layout.to_devices(np.stack([np.asarray(seed_keys(s)) for s in run.seeds]))
    box = {"carry": init(keys[:, :, 0], keys[:, :, 1]), "i": 0}

    def timed() -> float:
        start = time.perf_counter()
        box["carry"], out = chunk(box["carry"], jnp.int32(box["i"] * steps))
        jax.block_until_ready(out)
        box["i"] += 1
        return time.perf_counter() - start

    timed()  # compiles the warm-up's program, and fills past the first batch
    timed()  # compiles the program of every later chunk (`make_functions`)
    return timed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--note", default="", help="what else the machine ran, for the record")
    args = parser.parse_args(argv)
    if args.steps < 1000 or args.steps % 1000 or args.rounds < 1:
        parser.error(f"--steps: a positive multiple of the episode length (1000), got "
                     f"{args.steps}; --rounds: at least 1, got {args.rounds}")
    started = manifest.now()
    names = (REFERENCE,) + VARIANTS
    chunks = {n: compiled_chunk(n, args.steps) for n in names}
    rounds = {n: [] for n in names}
    for _ in range(args.rounds):
        for name in names:
            rounds[name].append(SEEDS * args.steps / chunks[name]())
    best = {n: max(r) for n, r in rounds.items()}
    for name in names:
        print(f"{name:>24}: {best[name]:6.0f} seed-steps/s ({best[name] / best[REFERENCE]:.2f}x "
              f"the reference; rounds {min(rounds[name]):.0f}-{max(rounds[name]):.0f})")
    device = manifest.device_description()
    write_json_atomic(record_path(device), {
        "reference": REFERENCE, "seed_steps_per_s": best, "rounds_seed_steps_per_s": rounds,
        "seeds": SEEDS, "steps": args.steps, "device": device,
        "packages": manifest.package_versions(), "git_commit": manifest.git_commit(),
        "started": started, "finished": manifest.now(), "command": " ".join(sys.argv),
        "peak_memory_gib": manifest.peak_memory_gib(), "note": args.note})
    print(json.dumps({"recorded": str(record_path(device).name)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
