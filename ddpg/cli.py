"""Command line: ``python -m ddpg train|run|analyse|status|cancel ...``.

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
    t.add_argument("--episode-length", type=int, default=TaskConfig.episode_length,
                   help="control steps per episode")
    t.add_argument("--control-timestep", type=float, default=TaskConfig.control_timestep,
                   help="seconds per control step, a multiple of the 0.01 s physics step")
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
    r = sub.add_parser("run", help="run declared experiments (experiments.yaml), one job each")
    r.add_argument("names", nargs="*", help="experiment names (or --all)")
    r.add_argument("--all", action="store_true", help="every declared experiment")
    r.add_argument("--profile", default="smoke", help="a profile of experiments.yaml")
    r.add_argument("--executor", default="inline",
                   help="inline (here, one after another), local (subprocess jobs) or slurm")
    r.add_argument("--partition", default=None, help="SLURM partition")
    r.add_argument("--time", type=int, default=24 * 60, help="job time limit, minutes")
    r.add_argument("--gpus", type=int, default=0, help="GPUs per SLURM job")
    r.add_argument("--experiments", type=Path, default=None, help="another experiments file")
    a = sub.add_parser("analyse", help="run a declared analysis of the task (experiments.yaml)")
    a.add_argument("name", help="the analysis's name")
    a.add_argument("--experiments", type=Path, default=None, help="another experiments file")
    a.add_argument("--no-progress", action="store_true")
    s = sub.add_parser("status", help="list every declared run: state, progress, wall time")
    s.add_argument("--profile", default=None, help="only this profile")
    s.add_argument("--experiments", type=Path, default=None)
    c = sub.add_parser("cancel", help="cancel the submitted job of an experiment")
    c.add_argument("name")
    c.add_argument("--profile", default="smoke")
    c.add_argument("--experiments", type=Path, default=None)
    return parser


def run_command(args) -> int:
    from ddpg import jobs
    from ddpg.experiments import load_registry

    registry = load_registry(args.experiments)
    if args.all == bool(args.names):
        raise ValueError("run: give experiment names or --all, not both or neither")
    names = registry.names if args.all else args.names
    options = jobs.SlurmOptions(partition=args.partition, time_minutes=args.time, gpus=args.gpus)
    records = jobs.submit(names, args.profile, args.executor, options, registry)
    for record in records:
        print(f"submitted {record['experiment']} [{record['profile']}]: "
              f"{record['executor']} job {record['job_id']}")
    if args.executor == "inline":
        print(jobs.format_table(jobs.status_table([args.profile], registry)))
    return 0


def analyse_command(args) -> int:
    from ddpg import analysis
    from ddpg.experiments import load_registry

    spec = load_registry(args.experiments).resolve_analysis(args.name)
    result = analysis.run(spec, show_progress=not args.no_progress)
    print(f"wrote {analysis.results_folder(spec.name)} in {result['manifest']['wall_time_s']:.0f} s")
    return 0


def status_command(args) -> int:
    from ddpg import jobs
    from ddpg.experiments import load_registry

    registry = load_registry(args.experiments)
    profiles = [args.profile] if args.profile else None
    if args.profile and args.profile not in registry.profiles:
        raise ValueError(f"--profile: unknown {args.profile!r}; allowed: {', '.join(registry.profiles)}")
    print(jobs.format_table(jobs.status_table(profiles, registry)))
    return 0


def cancel_command(args) -> int:
    from ddpg import jobs
    from ddpg.experiments import load_registry

    print(jobs.cancel(args.name, args.profile, load_registry(args.experiments)))
    return 0


def resolve_train(args):
    """Build and validate every config from the arguments; raises ValueError."""
    cls = config_lib.config_class(args.algorithm)
    agent_config = config_lib.with_overrides(cls(), _key_values(args.overrides, "--set"))
    task = TaskConfig(reward=args.reward,
                      reward_params=_numbers(_key_values(args.reward_param, "--reward-param"),
                                             "--reward-param"),
                      start=args.start, observation=args.observation,
                      episode_length=args.episode_length,
                      control_timestep=args.control_timestep)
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
            "started": started, "finished": manifest.now(), "wall_time_s": round(wall, 2),
            "peak_memory_gib": manifest.peak_memory_gib()}
    folder = outputs.write_run(args.out, config, result, info)
    mean_final = result.test_returns[:, -1].mean()
    print(f"wrote {folder}: final test return {mean_final:.1f} (mean over seeds), {wall:.0f} s")
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        commands = {"train": train_command, "run": run_command, "analyse": analyse_command,
                    "status": status_command, "cancel": cancel_command}
        return commands[args.command](args)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 1
