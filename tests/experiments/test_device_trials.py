"""scripts/device_trials.py (trial groups on a borrowed machine, merged back here) and
scripts/offline_bundle.py (the packages such a machine lacks)."""
import json
import sys
import tarfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
import device_trials  # noqa: E402
import offline_bundle  # noqa: E402

from ddpg.experiments import store  # noqa: E402

# The tiny experiment of the store's tests: trials of a few hundred steps.
from test_store import TINY_YAML  # noqa: E402


def test_a_name_may_carry_its_profile_and_a_wrong_one_is_named(tiny_registry):
    registry = tiny_registry(TINY_YAML)
    assert device_trials.parse_names(["tiny", "other/tiny", "smoke/tiny"], "smoke", registry) == [
        ("smoke", "tiny"), ("other", "tiny")]
    with pytest.raises(ValueError, match="unknown profile 'full'; allowed: smoke, other"):
        device_trials.parse_names(["full/tiny"], "smoke", registry)
    with pytest.raises(ValueError, match="unknown experiment 'baseline'; allowed: tiny"):
        device_trials.parse_names(["baseline"], "smoke", registry)


def test_pending_groups_leave_out_the_stored_trials_in_order():
    assert device_trials.pending_groups(range(10), {0, 1, 5}, 3) == [(2, 3, 4), (6, 7, 8), (9,)]
    assert device_trials.pending_groups(range(3), {0, 1, 2}, 3) == []


def test_the_estimate_prices_a_shape_by_its_own_groups_and_a_new_one_at_the_slowest():
    estimate = device_trials.Estimate(compile_s=60.0)
    assert estimate.seconds("a", 1000) is None  # nothing run: the first group runs
    estimate.observe("a", 1000, 70.0)  # its first group paid 60 s of compilation
    assert estimate.seconds("a", 2000) == pytest.approx(20.0)
    estimate.observe("b", 1000, 100.0)  # 0.04 s per seed-step
    estimate.observe("a", 1000, 5.0)  # faster once compiled: the best rate is kept
    assert estimate.seconds("a", 1000) == pytest.approx(5.0)
    assert estimate.seconds("c", 1000) == pytest.approx(40.0 + 60.0)


def test_a_listing_of_another_config_holds_no_trials(tiny_registry):
    experiment = tiny_registry(TINY_YAML).resolve("tiny", "smoke")
    good = {"smoke/tiny": {"config_hash": experiment.config_hash, "trials": [0, 2]}}
    assert device_trials.listed_trials(good, experiment) == {0, 2}
    stale = {"smoke/tiny": {"config_hash": "0" * 16, "trials": [0, 2]}}
    assert device_trials.listed_trials(stale, experiment) == set()
    assert device_trials.listed_trials(good, tiny_registry(TINY_YAML).resolve("tiny", "other")) == set()


def test_groups_run_elsewhere_skip_listed_trials_pack_after_each_group_and_merge_here(
        tiny_registry, tmp_path, monkeypatch):
    """The round trip on the CPU: trial 0 is listed as stored (elsewhere), so trials 1 and
    2 run, as one group; it leaves a whole archive; a second command with the same folders
    runs nothing; the archive merges into another store, and that store's listing names
    what it merged."""
    registry = tiny_registry(TINY_YAML)
    experiment = registry.resolve("tiny", "smoke")
    listing = tmp_path / "stored.json"
    listing.write_text(json.dumps(
        {"smoke/tiny": {"config_hash": experiment.config_hash, "trials": [0]}}))
    out, packed = tmp_path / "device", tmp_path / "packed"
    args = ["tiny", "--profile", "smoke", "--stored", str(listing), "--group-size", "2",
            "--out", str(out), "--pack-to", str(packed), "--compile-s", "0"]
    assert device_trials.main(args) == 0
    record = json.loads((packed / device_trials.RECORD).read_text())
    assert [g["trials"] for g in record["groups"]] == [[1, 2]]
    assert not list(packed.glob("*.partial"))
    with tarfile.open(packed / device_trials.ARCHIVE) as tar:
        assert "smoke/tiny/manifest.json" in tar.getnames()

    (packed / device_trials.RECORD).unlink()
    assert device_trials.main(args) == 0  # everything is stored: nothing runs, nothing packs
    assert not (packed / device_trials.RECORD).exists()

    here = tmp_path / "here"
    monkeypatch.setenv("DDPG_RESULTS", str(here))
    assert device_trials.main(["--unpack", str(packed / device_trials.ARCHIVE)]) == 0
    assert store.load(experiment).trials == (1, 2)
    assert device_trials.list_stored([experiment]) == {
        "smoke/tiny": {"config_hash": experiment.config_hash, "trials": [1, 2]}}


def test_the_bundle_takes_the_dependencies_for_that_python_and_leaves_out_the_skipped():
    packages = offline_bundle.closure(("dm-haiku", "mujoco"), ("numpy",), "3.11")
    assert {"dm-haiku", "jmp", "tabulate", "absl-py", "mujoco", "mujoco-core"} <= set(packages)
    assert "numpy" not in packages  # skipped, and so never walked into
    assert "mujoco-studio" not in packages  # the browser viewer: training never loads it
    with pytest.raises(ValueError, match="not-a-package: not installed here"):
        offline_bundle.closure(("not-a-package",), (), "3.11")


def test_a_listing_that_is_not_one_is_named(tmp_path):
    path = tmp_path / "stored.json"
    path.write_text("[1, 2]")
    with pytest.raises(ValueError, match="--stored .*stored.json: not a listing"):
        device_trials.read_listing(path)
    path.write_text("{half")
    with pytest.raises(ValueError, match="--stored .*stored.json: not a listing"):
        device_trials.read_listing(path)
