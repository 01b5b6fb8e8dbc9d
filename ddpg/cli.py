"""Command line: ``python -m ddpg train ...``.

Everything is validated before anything runs or is written: an unknown reward, a
mistyped config field, a negative step count or a batch larger than the memory fails
at once with a message that names the field and what it allows.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ddpg import config as config_lib
from ddpg import manifest, outputs
from ddpg.run_config import BACKENDS, RunConfig
from tasks.config import OBSERVATIONS, STARTS, TaskConfig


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
    t = sub.add_parser("train", help="train DDPG or DQN on the cart-pole and write the results")
    t.add_argument("--algorithm", default="ddpg", help="ddpg or dqn")
    t.add_argument("--reward", default="handcrafted",
                   help="handcrafted, sparse, swingup or swingup_sparse")
    t.add_argument("--reward-param", action="append", metavar="NAME=VALUE",
                   help="a parameter of the reward, e.g. magnitude=4 or shift=-0.5 (repeatable)")
    t.add_argument("--start", default="swingup", help=f"one of {', '.join(STARTS)}")
    t.add_argument("--observation", default="state", help=f"one of {', '.join(OBSERVATIONS)}")
    t.add_argument("--episode-length", type=int, default=1000)
    t.add_argument("--set", action="append", metavar="FIELD=VALUE", dest="overrides",
                   help="any field of the algorithm's config, e.g. batch_size=64 (repeatable)")
    t.add_argument("--steps", type=int, required=True, help="environment steps per seed")
    t.add_argument("--seeds", type=int, nargs="+", default=[0])
    t.add_argument("--eval-every", type=int, default=10_000)
    t.add_argument("--eval-episodes", type=int, default=2)
    t.add_argument("--backend", default="mjx", help=f"one of {', '.join(BACKENDS)}")
    t.add_argument("--out", type=Path, required=True, help="output folder")
    t.add_argument("--overwrite", action="store_true", help="replace a complete output folder")
    t.add_argument("--no-progress", action="store_true")
    return parser


def resolve_train(args):
    """Build and validate every config from the arguments; raises ValueError."""
    cls = config_lib.config_class(args.algorithm)
    agent_config = config_lib.with_overrides(cls(), _key_values(args.overrides, "--set"))
    task = TaskConfig(reward=args.reward,
                      reward_params=_numbers(_key_values(args.reward_param, "--reward-param"),
                                             "--reward-param"),
                      start=args.start, observation=args.observation,
                      episode_length=args.episode_length)
    run = RunConfig(total_steps=args.steps, seeds=tuple(args.seeds), eval_every=args.eval_every,
                    eval_episodes=args.eval_episodes, backend=args.backend)
    run.validate(task.episode_length)
    if outputs.is_complete(args.out) and not args.overwrite:
        raise ValueError(f"--out: {args.out} already holds a complete run; "
                         "pass --overwrite to replace it")
    return agent_config, task, run


def train_command(args) -> int:
    from ddpg.train import timed_train

    agent_config, task, run = resolve_train(args)
    started = manifest.now()
    result, wall = timed_train(agent_config, task, run, show_progress=not args.no_progress)
    config = {"algorithm": args.algorithm, "agent": config_lib.to_dict(agent_config),
              "task": task.to_dict(), "run": run.to_dict()}
    info = {"command": "python -m ddpg " + " ".join(sys.argv[1:]), "git_commit": manifest.git_commit(),
            "packages": manifest.package_versions(), "device": manifest.device_description(),
            "started": started, "finished": manifest.now(), "wall_time_s": round(wall, 2)}
    folder = outputs.write_run(args.out, config, result, info)
    mean_final = result.test_returns[:, -1].mean()
    print(f"wrote {folder}: final test return {mean_final:.1f} (mean over seeds), {wall:.0f} s")
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "train":
            return train_command(args)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 1
