"""The command line: bad input fails at once and writes nothing; a run writes a
complete, atomic output folder."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from ddpg.cli.main import main
from ddpg.training import outputs

TINY = ["--set", "actor_hidden=16,16", "--set", "critic_hidden=16,16", "--set", "batch_size=8",
        "--set", "replay_capacity=200", "--set", "warmup_steps=20", "--episode-length", "20",
        "--eval-every", "40", "--eval-episodes", "1", "--no-progress"]


@pytest.mark.parametrize("args,message", [
    (["--reward", "foo"], "reward: unknown name 'foo'; allowed: handcrafted, sparse, swingup"),
    (["--steps", "-5"], "total_steps: must be an integer >= 1, got -5"),
    (["--set", "batchsize=3"], "unknown field 'batchsize' (did you mean 'batch_size'?)"),
    (["--set", "batch_size=64", "--set", "replay_capacity=32"],
     "batch_size: 64 is larger than replay_capacity 32"),
    (["--reward-param", "k=4", "--reward", "sparse"], "unknown parameter 'k' for reward 'sparse'"),
    (["--reward-param", "magnitude=four", "--reward", "sparse"], "must be a number"),
    (["--algorithm", "ppo"], "algorithm: unknown 'ppo'; allowed: ddpg, dqn"),
    (["--backend", "tpu"], "backend: unknown 'tpu'; allowed: mjx, dm_control"),
    (["--start", "upright"], "start: unknown 'upright'"),
    (["--control-timestep", "0.015"], "control_timestep: must be a positive multiple of the "
                                      "physics step 0.01 s"),
    (["--set", "time_limit=never"], "time_limit: unknown 'never'; allowed: terminal, bootstrap"),
])
def test_bad_input_fails_before_anything_is_written(tmp_path, capsys, args, message):
    out = tmp_path / "run"
    argv = ["train", "--steps", "1000", "--eval-every", "1000", "--out", str(out)]
    code = main(argv + args)
    assert code == 2
    assert message in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_train_writes_a_complete_run_and_refuses_to_overwrite_it(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "--backend", "dm_control", "--steps", "80", "--seeds", "0", "1",
            "--out", str(out)] + TINY
    assert main(argv) == 0
    assert outputs.is_complete(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temporary left
    config = json.loads((out / "config.json").read_text())
    assert config["agent"]["batch_size"] == 8 and config["task"]["episode_length"] == 20
    assert config["run"]["seeds"] == [0, 1]
    manifest = json.loads((out / "manifest.json").read_text())
    for key in ("git_commit", "packages", "device", "started", "finished", "wall_time_s", "command"):
        assert key in manifest
    metrics = outputs.read_metrics(out)
    assert metrics["test_returns"].shape == (2, 3, 1)
    assert metrics["train_returns"].shape == (2, 4)
    params = np.load(out / "final_params.npz")
    assert any(k.startswith("actor/") for k in params.files)
    assert not any(k.startswith("critic/") for k in params.files)  # only what acts is kept
    capsys.readouterr()
    assert main(argv) == 2
    assert "already holds a complete run" in capsys.readouterr().err


def test_train_help_lists_every_config_field_with_its_default():
    import dataclasses
    import re

    from ddpg.agents.config import DDPGConfig, DQNConfig
    from ddpg.training.run_config import RunConfig
    from tasks.config import TaskConfig

    done = subprocess.run([sys.executable, "-m", "ddpg", "train", "--help"], capture_output=True,
                          text=True, check=True, env={**os.environ, "COLUMNS": "100"})
    text = re.sub(r"\s+", " ", done.stdout)
    assert "--reward-param" in text and "--set FIELD=VALUE" in text
    # Each option's help: from its line of the options list to the next option's.
    blocks, current = {}, None
    for line in done.stdout.split("options:", 1)[1].splitlines():
        if line.startswith("  -"):
            current = line.split()[0].rstrip(",")
            blocks[current] = line
        elif current and line.startswith("   "):
            blocks[current] += " " + line.strip()
    for cls in (DDPGConfig, DQNConfig, TaskConfig, RunConfig):
        for field in dataclasses.fields(cls):
            if field.name == "reward_params":
                continue  # --reward-param NAME=VALUE, repeatable
            flag = "--" + field.name.replace("_", "-")
            assert flag in blocks, flag
            block = re.sub(r"\s+", " ", blocks[flag])
            if field.default is dataclasses.MISSING:
                assert "none: required" in block, (flag, block)
                continue
            value = field.default
            shown = ",".join(map(str, value)) if isinstance(value, tuple) else \
                str(value).lower() if isinstance(value, bool) else str(value)
            assert shown in block, (flag, shown, block)
    # Allowed values are listed for the fields that take a name.
    assert "[allowed: off, canonical, ddpg_paper, layer_norm, weight_norm]" in text
    assert "[allowed: terminal, bootstrap]" in text and "[allowed: mjx, dm_control]" in text


@pytest.mark.parametrize("args,message", [
    (["--num-actions", "3"], "--num-actions: not a field of DDPGConfig (--algorithm); allowed:"),
    (["--batch-size", "x"], "batch_size: cannot read 'x' as an integer"),
    (["--time-limit", "never"], "time_limit: unknown 'never'; allowed: terminal, bootstrap"),
    (["--seeds", "0", "a"], "seeds: cannot read 'a' as an integer"),
])
def test_generated_flags_fail_with_the_configs_messages(tmp_path, capsys, args, message):
    out = tmp_path / "run"
    code = main(["train", "--steps", "1000", "--eval-every", "1000", "--out", str(out)] + args)
    assert code == 2 and message in capsys.readouterr().err
    assert not out.exists()


def test_a_field_flag_is_the_same_as_set(tmp_path):
    from ddpg.cli.main import build_parser, resolve_train

    base = ["train", "--steps", "1000", "--eval-every", "1000", "--out", str(tmp_path / "r")]
    by_flag = resolve_train(build_parser().parse_args(base + ["--batch-size", "64",
                                                              "--actor-hidden", "8,8",
                                                              "--use-replay", "false"]))
    by_set = resolve_train(build_parser().parse_args(base + ["--set", "batch_size=64", "--set",
                                                             "actor_hidden=8,8", "--set",
                                                             "use_replay=false"]))
    assert by_flag == by_set and by_flag[0].batch_size == 64 and by_flag[0].actor_hidden == (8, 8)


def test_interrupted_write_leaves_nothing_that_looks_complete(tmp_path, monkeypatch):
    from ddpg.training.result import TrainResult

    result = TrainResult(np.arange(2), np.zeros((1, 2, 1)), np.zeros((1, 2, 5, 3)),
                         np.zeros((1, 1)), {})

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(KeyboardInterrupt):
        outputs.write_run(tmp_path / "run", {}, result, {})
    assert list(tmp_path.iterdir()) == []
    assert not outputs.is_complete(tmp_path / "run")


def test_compact_goes_past_a_damaged_result_names_it_and_fails(tiny_registry, monkeypatch, capsys,
                                                               tmp_path):
    from ddpg.experiments import store

    tiny_registry("""
profiles:
  smoke: {seeds: 1, steps: 1000, eval_every: 1000, eval_episodes: 1}
experiments:
  first: {figure: "test", algorithm: ddpg, budget: 1000}
  second: {figure: "test", algorithm: ddpg, budget: 1000}
  third: {figure: "test", algorithm: ddpg, budget: 1000}
""")
    seen = []

    def rewrite(experiment, score=None):
        seen.append(experiment.name)
        if experiment.name == "first":
            raise store.DamagedResult(tmp_path, "metrics.npz", "truncated")
        return None if experiment.name == "third" else object()

    monkeypatch.setattr(store, "rewrite", rewrite)
    assert main(["compact", "--profile", "smoke"]) == 1
    assert seen == ["first", "second", "third"]  # the damaged one did not stop the rest
    out, err = capsys.readouterr()
    assert "second [smoke]:" in out and "first" not in out and "third" not in out
    assert "first [smoke]: not compacted:" in err and "metrics.npz: truncated" in err
    assert "compact: 1 damaged result(s) left as they are: first [smoke]" in err
