"""Cross-check: our DDPG set up as stable-baselines3's DDPG defaults, on dm_control's
own cart-pole swing-up (its reward, its 5-d cos/sin observation, 1000-step episodes).

A silent defect in our DDPG must not pass for a finding about the thesis. A stock
DDPG learns this task within tens of thousands of steps (stable-baselines3 2.9.2 here:
test returns 503 and 516 after 25k steps on two of three seeds, 721 after 50k on one;
the third seed sat at ~74), so ours, configured the same way, must too.

Settings, as stable-baselines3's DDPG: batch 256, Adam 1e-3 for both networks, tau
0.005, no L2, 1M memory, uniform random actions for the first 100 steps then learning
every step, OU noise sigma 0.2 / theta 0.15 / dt 0.01, 400-300 networks with the action
entering the critic at its input and PyTorch's default initialisation, U(+-1/sqrt(fan_in)),
for every layer (the DDPG paper's U(+-3e-3) final layers make the critic nearly flat in the
action; Adam then turns its tiny, same-signed action gradient into full steps, and at
actor learning rate 1e-3 the policy saturates at one rail within a thousand updates).

Each seed is one run written to its own file when done, so an interrupted check
resumes by skipping the seeds already finished. Prints the mean test return (2
episodes of the deterministic policy) at 25k and 50k steps.

    python benchmarks/crosscheck_sb3_defaults.py [--steps 50000] [--seeds 0 1 2] [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from ddpg.experiments import manifest
from ddpg.agents.config import to_dict
from ddpg.experiments.registry import load_registry
from ddpg.training.run_config import RunConfig
from ddpg.experiments.store import write_json_atomic
from ddpg.training.train import train

# The settings live in one place: the experiment `sb3_defaults` of experiments.yaml (which
# the book also shows, trained on the fast path). Here they run on the host loop.
_EXPERIMENT = load_registry().resolve("sb3_defaults", "full")
SB3_DEFAULTS = _EXPERIMENT.agent
TASK = _EXPERIMENT.task


def run_seed(seed: int, steps: int, eval_every: int, out: Path) -> dict:
    path = out / f"seed_{seed}.json"
    if path.exists():
        return json.loads(path.read_text())
    run = RunConfig(total_steps=steps, seeds=(seed,), eval_every=eval_every, eval_episodes=2)
    start = time.time()
    result = train(SB3_DEFAULTS, TASK, run)
    record = {"seed": seed, "eval_steps": result.eval_steps.tolist(),
              "test_returns": result.test_returns[0].mean(-1).tolist(),
              "wall_time_s": round(time.time() - start, 1)}
    write_json_atomic(path, record)
    return record


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path, default=Path("runs/crosscheck_sb3_defaults"),
                        help="per-seed files (the resume points) and summary.json")
    parser.add_argument("--record", type=Path, default=None,
                        help="also copy summary.json here, e.g. benchmarks/results/crosscheck.json")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    started, commit = manifest.now(), manifest.git_commit()  # the code that runs, at the start
    records = [run_seed(s, args.steps, args.eval_every, args.out) for s in args.seeds]
    steps = records[0]["eval_steps"]
    returns = np.array([r["test_returns"] for r in records])  # (seeds, evaluations)
    print(f"our DDPG at stable-baselines3's defaults, dm_control cartpole swingup, "
          f"{len(records)} seeds")
    for point in (25_000, 50_000):
        if point in steps:
            i = steps.index(point)
            per_seed = ", ".join(f"{v:.0f}" for v in returns[:, i])
            print(f"  after {point:>6} steps: mean {returns[:, i].mean():.0f} (seeds: {per_seed})")
    summary = {"config": to_dict(SB3_DEFAULTS), "task": TASK.to_dict(), "records": records,
               "git_commit": commit, "packages": manifest.package_versions(),
               "device": manifest.device_description(), "started": started,
               "finished": manifest.now(), "command": " ".join(sys.argv)}
    for path in [args.out / "summary.json"] + ([args.record] if args.record else []):
        write_json_atomic(path, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
