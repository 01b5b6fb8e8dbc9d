"""The store: trial groups merged into one result, checksums that name a damaged file,
runs that refuse to interleave, and a status table that never raises."""
import dataclasses
import errno
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import tiny_yaml
from ddpg import book
from ddpg.experiments import runner, status, store, trials as trial_ranges
from ddpg.experiments.loading import load_policy, run_or_load
from ddpg.experiments.registry import load_registry
from ddpg.experiments.store import DamagedResult

TINY_YAML = tiny_yaml(seeds=3, steps=300, eval_every=100, hidden=8, batch_size=8,
                      replay_capacity=300, warmup_steps=50, episode_length=50,
                      other_profile="{seeds: 3, steps: 200, eval_every: 100, eval_episodes: 1}")


@pytest.fixture
def tiny(tiny_registry):
    return tiny_registry(TINY_YAML)


@pytest.fixture(scope="module")
def _template(tmp_path_factory):
    """A complete tiny result, run once for all the fault tests."""
    root = tmp_path_factory.mktemp("template")
    (root / "experiments.yaml").write_text(TINY_YAML)
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("DDPG_RESULTS", str(root / "results"))
        runner.run_experiment(load_registry(root / "experiments.yaml").resolve("tiny", "smoke"),
                              show_progress=False)
    return root / "results" / "smoke" / "tiny"


@pytest.fixture
def stored(tiny, _template):
    """A copy of the template result in this test's store."""
    shutil.copytree(_template, store.result_folder("smoke", "tiny"))
    return store.load(tiny.resolve("tiny", "smoke"))


def test_trials_parse_and_format():
    assert trial_ranges.parse_trials("0-4", 10) == (0, 1, 2, 3, 4)
    assert trial_ranges.parse_trials("7, 0,2-3", 10) == (0, 2, 3, 7)
    assert trial_ranges.format_trials((0, 1, 2, 4, 6, 7)) == "0-2,4,6-7"
    with pytest.raises(ValueError, match="--trials: trials must be 0 to 9 for this profile, got 10"):
        trial_ranges.parse_trials("8-10", 10)
    with pytest.raises(ValueError, match="--trials: expected trial numbers"):
        trial_ranges.parse_trials("first", 10)


def test_groups_merge_into_the_result_of_one_run(tiny, tmp_path, monkeypatch):
    experiment = tiny.resolve("tiny", "smoke")
    first = runner.run_experiment(experiment, trials=(2,), show_progress=False)
    assert first.trials == (2,) and not first.complete
    # A partial result is shown as such: "n of N trials" and a provisional verdict.
    shown = book.Shown(run_or_load("tiny", "smoke", tiny, max_seconds=0), "smoke", "smoke")
    assert "1 of 3 trials" in shown.note and "provisional" in shown.note and shown.provisional
    assert status.run_status("smoke", "tiny", tiny)["state"] == "partial"
    assert "partial 1/3" in status.format_table(status.status_table(["smoke"], tiny))
    # The rest (trials not stored yet) in a second sitting; trial 2 is not run again.
    merged = runner.run_experiment(experiment, show_progress=False)
    assert merged.trials == (0, 1, 2) and merged.complete
    assert [g["trials"] for g in merged.manifest["groups"]] == [[0, 1], [2]]
    assert all(g["git_commit"] and g["device"] and g["finished"] for g in merged.manifest["groups"])
    assert not book.Shown(merged, "smoke", "smoke").provisional
    # Bit-identical to all trials run together, metrics and final networks alike.
    monkeypatch.setenv("DDPG_RESULTS", str(tmp_path / "together"))
    together = runner.run_experiment(experiment, show_progress=False)
    assert set(together.metrics) == set(merged.metrics)
    for key in together.metrics:
        np.testing.assert_array_equal(merged.metrics[key], together.metrics[key], err_msg=key)
    a, b = store.read_params(merged), store.read_params(together)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_a_group_of_another_config_is_refused_and_one_of_this_config_merged(tiny, tmp_path,
                                                                            monkeypatch):
    experiment = tiny.resolve("tiny", "smoke")
    monkeypatch.setenv("DDPG_RESULTS", str(tmp_path / "elsewhere"))
    runner.run_experiment(experiment, trials=(0,), show_progress=False)
    runner.run_experiment(tiny.resolve("tiny", "other"), trials=(1,), show_progress=False)
    monkeypatch.setenv("DDPG_RESULTS", str(tmp_path / "results"))
    runner.run_experiment(experiment, trials=(1,), show_progress=False)
    elsewhere = tmp_path / "elsewhere"
    # The other profile's folder under this experiment's name: another config.
    with pytest.raises(ValueError, match="a result of another config .* is not merged"):
        store.import_result(experiment, elsewhere / "other" / "tiny")
    merged = store.import_result(experiment, elsewhere / "smoke" / "tiny")
    assert merged.trials == (0, 1)
    # The same trial twice is refused; nothing is lost.
    with pytest.raises(ValueError, match="trials 0 would be stored twice"):
        store.import_result(experiment, elsewhere / "smoke" / "tiny")
    assert store.load(experiment).trials == (0, 1)
    # The command line's merge walks a results folder: refuses the other config by name.
    proc = subprocess.run([sys.executable, "-m", "ddpg", "merge", str(elsewhere)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "tiny" in proc.stderr, proc.stderr[-2000:]


def _damage(folder: Path, how: str) -> str:
    path = folder / "metrics.npz"
    if how == "truncated":
        path.write_bytes(path.read_bytes()[:200])
    elif how == "edited":
        data = bytearray(path.read_bytes())
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))
    elif how == "missing":
        path.unlink()
    elif how == "manifest":
        text = (folder / "manifest.json").read_text()
        (folder / "manifest.json").write_text(text[: len(text) // 2])
        return "manifest.json"
    return "metrics.npz"


@pytest.mark.parametrize("how,reason", [
    ("truncated", "bytes, the manifest says"), ("edited", "checksum differs"),
    ("missing", "missing"), ("manifest", "not valid JSON")])
def test_a_damaged_result_is_named_never_read_and_status_still_prints(tiny, stored, how, reason):
    name = _damage(stored.folder, how)
    command = "python -m ddpg run tiny --profile smoke"
    with pytest.raises(DamagedResult, match=reason) as caught:
        run_or_load("tiny", "smoke", tiny, max_seconds=0)
    assert name in str(caught.value) and command in str(caught.value)
    with pytest.raises(DamagedResult):
        load_policy("tiny", "smoke", 0, registry=tiny)
    row = status.run_status("smoke", "tiny", tiny)
    assert row["state"] == "damaged" and name in row["problem"]
    table = status.format_table(status.status_table(registry=tiny))
    assert "damaged" in table and command in table
    proc = subprocess.run([sys.executable, "-m", "ddpg", "status"], capture_output=True, text=True)
    assert proc.returncode == 0 and "damaged" in proc.stdout, proc.stderr[-2000:]
    # Its trials count as none still to come.
    assert "smoke: 0 of 1 experiments complete, 0 of 3 trials stored" in proc.stdout


def test_the_book_shows_a_damaged_results_fallback_and_the_damage(tiny, stored, monkeypatch):
    _damage(stored.folder, "edited")
    runner.run_experiment(tiny.resolve("tiny", "other"), show_progress=False)
    result = run_or_load("tiny", "smoke", tiny, max_seconds=0, fallback="other")
    assert result.experiment.profile == "other" and result.fallback_from == "smoke"
    shown = book.Shown(result, "other", "smoke")
    assert "damaged (metrics.npz" in shown.note and "python -m ddpg run tiny --profile smoke" in shown.note


def test_rerunning_a_damaged_result_sets_it_aside_and_replaces_it(tiny, stored):
    _damage(stored.folder, "truncated")
    again = runner.run_experiment(tiny.resolve("tiny", "smoke"), show_progress=False)
    np.testing.assert_array_equal(again.test_returns, stored.test_returns)
    kept = list(store.work_folder("smoke", "tiny").glob("damaged-*/metrics.npz"))
    assert len(kept) == 1  # nothing is lost: the damaged folder is kept aside, unread


def test_a_second_run_of_the_same_trials_refuses_at_once(tiny):
    experiment = tiny.resolve("tiny", "smoke")
    with trial_ranges.trial_locks(store.locks_folder(experiment), (1,), "x"):
        proc = subprocess.run([sys.executable, "-m", "ddpg", "run", "tiny", "--profile", "smoke",
                               "--trials", "0-1"], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr[-2000:]
        assert "trial 1 is already being run (process" in proc.stderr
        # Another group of the same experiment is not blocked by it.
        other = runner.run_experiment(experiment, trials=(2,), show_progress=False)
        assert other.trials == (2,)
    # The refused run stored nothing: the result holds trial 2 alone.
    assert store.load(experiment).trials == (2,)


def test_an_unwritable_results_folder_is_refused_before_training(tiny, tmp_path, monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("DDPG_RESULTS", str(blocker / "results"))
    monkeypatch.setattr(runner, "_run_group", lambda *a, **k: pytest.fail("trained"))
    with pytest.raises(ValueError, match="results folder .*a_file/results/smoke: cannot be written"):
        runner.run_experiment(tiny.resolve("tiny", "smoke"), show_progress=False)


def test_trajectories_are_stored_at_half_precision_and_lose_nothing_read_from_them(stored):
    assert stored.test_trajectories.dtype == np.float16
    assert stored.test_returns.dtype == np.float32  # everything else as trained
    # Over the fields' range (+-3) half precision is within 2e-3 of the value trained.
    values = np.random.default_rng(0).uniform(-3, 3, (4, 5, 100, 3)).astype(np.float32)
    kept = store._storage_dtypes({"test_trajectories": values})["test_trajectories"]
    assert np.abs(kept.astype(np.float32) - values).max() <= 2e-3


def test_every_file_of_a_result_is_checksummed(stored):
    manifest = json.loads((stored.folder / "manifest.json").read_text())
    assert set(manifest["files"]) == {"config.json", "metrics.npz", "final_params.npz"}
    assert all(len(f["sha256"]) == 64 and f["bytes"] > 0 for f in manifest["files"].values())


def test_a_result_damaged_during_a_run_does_not_cost_the_new_trials(tiny, monkeypatch):
    experiment = tiny.resolve("tiny", "smoke")
    runner.run_experiment(experiment, trials=(0, 1), show_progress=False)
    real_merge = store.merge

    def damage_then_merge(e, parts, score=None):
        _damage(store.result_folder("smoke", "tiny"), "edited")
        return real_merge(e, parts, score)

    monkeypatch.setattr(store, "merge", damage_then_merge)
    kept = runner.run_experiment(experiment, trials=(2,), show_progress=False)
    assert kept.trials == (2,)  # the new trial landed; the damaged ones are kept aside
    assert len(list(store.work_folder("smoke", "tiny").glob("damaged-*/metrics.npz"))) == 1


def _write_legacy_manifest(folder):
    """Rewrite a result's manifest as results were written before checksums and trial
    groups: no `files`, `trials` or `groups`, the run's fields at the top."""
    manifest = json.loads((folder / "manifest.json").read_text())
    group = manifest["groups"][0]
    legacy = {k: v for k, v in manifest.items() if k not in ("files", "trials", "groups",
                                                            "trials_declared")}
    legacy.update({k: group[k] for k in ("command", "started", "wall_time_s", "git_commit",
                                         "device", "finished")})
    (folder / "manifest.json").write_text(json.dumps(legacy))


def test_a_result_of_the_older_format_loads_and_its_damage_is_still_caught(tiny, stored):
    """Results written before checksums and trial groups (no `files`, `trials`, `groups`)
    load as one group of every trial; a damaged array still fails, by the zip CRCs."""
    experiment = tiny.resolve("tiny", "smoke")
    folder = stored.folder
    _write_legacy_manifest(folder)
    np.savez(folder / "metrics.npz", **stored.metrics)  # uncompressed, as it was
    loaded = store.load(experiment)
    assert loaded.trials == (0, 1, 2) and loaded.complete
    assert status.run_status("smoke", "tiny", tiny)["state"] == "done"
    _damage(folder, "edited")
    with pytest.raises(DamagedResult, match="metrics.npz: unreadable"):
        store.load(experiment)


def test_trials_added_to_an_older_result_merge_and_keep_only_the_acting_network(tiny, stored):
    """Older results also kept the critic; a new group merges with them all the same."""
    experiment = tiny.resolve("tiny", "smoke")
    folder = stored.folder
    metrics = {k: v if k in store.SHARED_METRICS else v[:2] for k, v in stored.metrics.items()}
    params = {k: v[:2] for k, v in store.read_params(stored).items()}
    params["critic/mlp/linear/w"] = np.zeros((2, 3, 3), np.float32)
    np.savez(folder / "metrics.npz", **metrics)
    np.savez(folder / "final_params.npz", **params)
    _write_legacy_manifest(folder)
    assert store.load(experiment).trials == (0, 1)
    merged = runner.run_experiment(experiment, show_progress=False)  # trial 2 alone runs
    assert merged.trials == (0, 1, 2) and [g["trials"] for g in merged.groups] == [[0, 1], [2]]
    kept = store.read_params(merged)
    assert set(kept) == set(params) - {"critic/mlp/linear/w"}
    np.testing.assert_array_equal(merged.test_returns, stored.test_returns)


def test_the_policies_of_every_trial_load_at_once_and_act_as_each_alone(tiny, stored):
    from ddpg.experiments.loading import load_policies

    policies = load_policies("tiny", "smoke", registry=tiny)
    assert sorted(policies) == [0, 1, 2]
    assert len({id(p._act) for p in policies.values()}) == 1  # compiled once
    obs = np.linspace(-1, 1, 4).astype(np.float32)  # the 4-d state the tiny task observes
    actions = [float(policies[t](obs)[0]) for t in (0, 1, 2)]
    assert len(set(actions)) == 3  # each trial's own network
    for t in (0, 1, 2):
        assert float(load_policy("tiny", "smoke", t, registry=tiny)(obs)[0]) == actions[t]


def test_trajectories_are_kept_at_evenly_spread_evaluations_the_first_and_last_included():
    assert store.trajectory_indices(101).tolist() == list(range(0, 101, 10))
    assert store.trajectory_indices(21).tolist() == list(range(0, 21, 2))
    assert store.trajectory_indices(3).tolist() == [0, 1, 2]  # fewer than kept: all
    assert store.trajectory_indices(1).tolist() == [0]
    with pytest.raises(ValueError, match="evaluations must be >= 1"):
        store.trajectory_indices(0)


def test_a_stored_result_keeps_trajectories_at_those_evaluations_and_every_return(tiny, stored,
                                                                                  monkeypatch):
    """With 3 of the 4 evaluations kept: returns stay at all four, trajectories at the first,
    the third and the last, equal (to half precision) to the ones trained; a result stored
    with every trajectory is thinned when it is written again, and a new group merges."""
    experiment = tiny.resolve("tiny", "smoke")
    full = {k: v for k, v in stored.metrics.items()}
    assert stored.test_trajectories.shape[1] == len(stored.eval_steps) == 4
    np.testing.assert_array_equal(stored.trajectory_steps, stored.eval_steps)
    monkeypatch.setattr(store, "TRAJECTORY_EVALUATIONS", 3)
    # Trials 0-1 as an older store left them: every trajectory, no trajectory_steps.
    np.savez(stored.folder / "metrics.npz",
             **{k: v if k in store.SHARED_METRICS else v[:2] for k, v in full.items()
                if k != "trajectory_steps"})
    np.savez(stored.folder / "final_params.npz",
             **{k: v[:2] for k, v in store.read_params(stored).items()})
    _write_legacy_manifest(stored.folder)
    merged = runner.run_experiment(experiment, show_progress=False)  # trial 2 alone runs
    assert merged.trials == (0, 1, 2)
    np.testing.assert_array_equal(merged.trajectory_steps, full["eval_steps"][[0, 2, 3]])
    np.testing.assert_array_equal(merged.test_returns, full["test_returns"])
    np.testing.assert_array_equal(merged.test_trajectories,
                                  full["test_trajectories"][:, [0, 2, 3]].astype(np.float16))
    # What the book reads at the end is the last evaluation's trajectory.
    assert merged.trajectory_steps[-1] == merged.eval_steps[-1]


def test_compact_rewrites_a_result_in_the_current_format_and_keeps_its_groups(tiny, stored,
                                                                             monkeypatch):
    experiment = tiny.resolve("tiny", "smoke")
    # As an older store left it: every trajectory, no trajectory_steps.
    np.savez(stored.folder / "metrics.npz",
             **{k: v for k, v in stored.metrics.items() if k != "trajectory_steps"})
    _write_legacy_manifest(stored.folder)
    groups = store.load(experiment).groups
    monkeypatch.setattr(store, "TRAJECTORY_EVALUATIONS", 2)
    assert store.rewrite(tiny.resolve("tiny", "other")) is None  # nothing stored there
    rewritten = store.rewrite(experiment)
    assert rewritten.groups == groups and rewritten.trials == stored.trials
    np.testing.assert_array_equal(rewritten.trajectory_steps, stored.eval_steps[[0, 3]])
    np.testing.assert_array_equal(rewritten.test_returns, stored.test_returns)
    np.testing.assert_array_equal(rewritten.test_trajectories, stored.test_trajectories[:, [0, 3]])
    # The command line does the same to every stored result its patterns select; a result
    # already thinned is written as it is.
    proc = subprocess.run([sys.executable, "-m", "ddpg", "compact", "tin*", "--profile", "smoke"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "tiny [smoke]:" in proc.stdout and "MB ->" in proc.stdout
    again = store.load(experiment)
    assert again.groups == groups
    np.testing.assert_array_equal(again.test_trajectories, rewritten.test_trajectories)


def test_a_profile_that_keeps_no_networks_stores_none_and_says_so_when_a_policy_is_asked(
        tiny_registry):
    yaml_text = TINY_YAML.replace("other: {seeds: 3,", "other: {keep_networks: false, seeds: 3,")
    registry = tiny_registry(yaml_text)
    lean = registry.resolve("tiny", "other")
    assert not lean.keep_networks and registry.resolve("tiny", "smoke").keep_networks
    # Storage only: the config hash is that of the same profile without the field.
    assert lean.config_hash == tiny_registry(TINY_YAML).resolve("tiny", "other").config_hash
    registry = tiny_registry(yaml_text)
    result = runner.run_experiment(lean, trials=(0,), show_progress=False)
    assert not (result.folder / "final_params.npz").exists() and not result.has_networks
    assert store.load(lean).trials == (0,)
    merged = runner.run_experiment(lean, show_progress=False)  # and groups still merge
    assert merged.trials == (0, 1, 2) and not merged.has_networks
    with pytest.raises(ValueError, match=r"tiny \[other\]: the stored result keeps no network "
                                         r"parameters \(profile 'other' has keep_networks: false"):
        load_policy("tiny", "other", 0, registry=registry)
    # A result without networks merges into a store of that profile, not of one keeping them.
    elsewhere = store.result_folder("other", "tiny")
    copy = elsewhere.parent.parent / "copy" / "tiny"
    shutil.copytree(elsewhere, copy)
    shutil.rmtree(elsewhere)
    assert store.import_result(lean, copy).trials == (0, 1, 2)
    keeping = dataclasses.replace(lean, keep_networks=True)
    shutil.rmtree(elsewhere)
    with pytest.raises(ValueError, match=r"a group to merge keeps no network parameters, and this "
                                         r"profile keeps them"):
        store.import_result(keeping, copy)
    with pytest.raises(ValueError, match="profile 'smoke': keep_networks: must be true or false, "
                                         "got 'no'"):
        tiny_registry(TINY_YAML.replace("smoke: {seeds: 3,", "smoke: {keep_networks: 'no', seeds: 3,"))


def _disk_fills_after(monkeypatch, module, name, good_calls):
    """`module.name` (a writer such as np.savez) works `good_calls` times, then writes a
    few bytes and fails as a full disk does."""
    real, calls = getattr(module, name), []

    def writer(*args, **kwargs):
        calls.append(1)
        if len(calls) <= good_calls:
            return real(*args, **kwargs)
        f = next(a for a in args if hasattr(a, "write"))  # np.savez(f, ...), json.dump(x, f)
        f.write(b"x" * 64 if "b" in f.mode else "x" * 64)
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(module, name, writer)
    return real


def test_a_full_disk_ends_the_run_in_one_line_keeping_the_last_checkpoint(tiny, monkeypatch):
    """The first checkpoint is written, the second finds the disk full: the run stops with
    an error that names the folder, leaves no temporary file, keeps the first checkpoint
    and stores nothing that looks complete; the same run then resumes from it."""
    from ddpg.training import checkpoint, outputs

    experiment = tiny.resolve("tiny", "smoke")
    savez = _disk_fills_after(monkeypatch, checkpoint.np, "savez", good_calls=1)
    with pytest.raises(outputs.StorageFull, match="no space left on the device") as full:
        runner.run_experiment(experiment, show_progress=False, checkpoint_interval_s=0)
    work = store.run_folder(experiment, experiment.run.seeds)
    assert str(work) in str(full.value)
    assert not [p for p in work.parent.rglob("*") if ".tmp" in p.name]
    saved = np.load(work / "checkpoint.npz")
    assert json.loads(str(saved["meta"]))["chunks"] == 1  # the last good one, whole
    assert store.load(experiment) is None
    assert store.read_json(work / "status.json")["state"] == "failed"
    monkeypatch.setattr(checkpoint.np, "savez", savez)  # room again
    resumed = runner.run_experiment(tiny.resolve("tiny", "smoke"), show_progress=False)
    assert resumed.complete and resumed.groups[-1]["resumed_from_step"] == 100


def test_a_full_disk_is_one_clear_line_from_the_command_line(tiny, monkeypatch, capsys):
    from ddpg.cli.main import main

    _disk_fills_after(monkeypatch, store.json, "dump", good_calls=0)
    assert main(["run", "tiny", "--profile", "smoke"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "no space left" in err[0], err
    work = store.work_folder("smoke", "tiny")
    assert not [p for p in work.rglob("*") if ".tmp" in p.name]
