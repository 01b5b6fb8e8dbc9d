"""How far a profile's experiments have come (`ddpg.experiments.progress`), and what to run next in
the time a machine has (`ddpg.experiments.plan`, `python -m ddpg plan`)."""
import dataclasses
import json
import re

import pytest

from conftest import tiny_yaml
from ddpg.experiments import plan, progress, runner, store, trials as trial_ranges
from ddpg.experiments.progress import Progress, Rate
from ddpg.experiments.registry import load_registry

TINY_YAML = tiny_yaml(seeds=2, steps=600, eval_every=200, hidden=8, batch_size=4,
                      replay_capacity=100, warmup_steps=20, episode_length=20)

CPU = {"platform": "cpu", "device_kind": "cpu", "cpu": "x", "cpu_count": "2"}
GPU = {"platform": "gpu", "device_kind": "NVIDIA H100"}


def test_a_partial_result_counts_its_trials_and_a_stale_one_none(tiny_registry, monkeypatch):
    from ddpg.experiments import registry as registry_module

    tiny = tiny_registry(TINY_YAML)
    assert progress.suite_progress(["tiny"], "smoke", tiny) == [
        Progress("tiny", "test", "not run", 0, 2, 600,
                 shape=progress.cost_shape(tiny.resolve("tiny", "smoke")), warmup_steps=20)]
    runner.run_experiment(tiny.resolve("tiny", "smoke"), trials=(1,), show_progress=False)
    (row,) = progress.suite_progress(["tiny"], "smoke", tiny)
    assert (row.state, row.trials_stored, row.remaining_seed_steps, row.complete) == (
        "partial", 1, 600, False)
    (group,) = row.groups
    assert group["trials"] == [1] and group["device"]["platform"] == "cpu"
    rate = progress.measured_rate([row])
    # One trial kept one of the machine's devices busy: the rate is that of a full machine.
    busy = 1 / int(group["device"]["device_count"])
    assert rate.groups == 1 and rate.seed_steps_per_s == pytest.approx(
        600 / (group["wall_time_s"] * busy))
    # Trained by older code: nothing of it counts.
    monkeypatch.setattr(registry_module, "CODE_VERSION", registry_module.CODE_VERSION + 1)
    (row,) = progress.suite_progress(["tiny"], "smoke", tiny_registry(TINY_YAML))
    assert (row.state, row.trials_stored, row.remaining_seed_steps) == ("stale", 0, 1200)


def _row(name, stored, groups, declared=10, steps=1000):
    return Progress(name, "x", "partial", stored, declared, steps, tuple(groups))


def test_the_rate_counts_only_the_steps_each_group_trained_on_that_device():
    rows = [_row("a", 2, [{"trials": [0, 1], "device": CPU, "wall_time_s": 10.0,
                           "resumed_from_step": 0}]),
            # Resumed at 600 of 1000 steps: 400 steps per trial in its wall time.
            _row("b", 1, [{"trials": [0], "device": CPU, "wall_time_s": 5.0,
                           "resumed_from_step": 600},
                          {"trials": [1], "device": GPU, "wall_time_s": 1.0}])]
    rate = progress.measured_rate(rows)
    assert (rate.groups, rate.device_kind) == (2, "cpu")
    assert rate.seed_steps_per_s == pytest.approx((2 * 1000 + 400) / 15.0)
    assert rate.hours_for(int(rate.seed_steps_per_s) * 7200) == pytest.approx(2.0, rel=1e-3)
    assert progress.measured_rate(rows, "gpu").seed_steps_per_s == pytest.approx(1000.0)
    assert progress.measured_rate([_row("c", 0, [])]) is None


def test_a_group_that_left_devices_idle_is_rated_as_a_full_machine():
    two = dict(CPU, device_count="2")
    full = _row("a", 2, [{"trials": [0, 1], "device": two, "wall_time_s": 10.0}])
    half = _row("b", 1, [{"trials": [0], "device": two, "wall_time_s": 10.0}])
    # Both ran each seed at 100 steps/s per core, so both rate the machine at 200.
    assert progress.measured_rate([full]).seed_steps_per_s == pytest.approx(200.0)
    assert progress.measured_rate([half]).seed_steps_per_s == pytest.approx(200.0)
    assert progress.measured_rate([full, half]).seed_steps_per_s == pytest.approx(200.0)
    # And a later 1-trial group is planned at one core's 100 steps/s: 10 s, not 20.
    rate = progress.measured_rate([half])
    assert plan.group_seconds(1, 1000, rate, 2) == pytest.approx(10.0)
    # A manifest that does not say how many devices there were: the wall time as it is.
    unknown = _row("c", 1, [{"trials": [0], "device": CPU, "wall_time_s": 10.0}])
    assert progress.measured_rate([unknown]).seed_steps_per_s == pytest.approx(100.0)


def test_the_summary_line_adds_up_the_rows_it_is_given():
    group = {"trials": [0, 1], "device": CPU, "wall_time_s": 2000.0}
    rows = [_row("a", 10, [group] * 5), _row("b", 2, [group]), _row("c", 0, [])]
    # 8 + 10 trials of 1000 steps to go, at (5 + 1) * 2000 seed-steps per 12,000 s.
    assert progress.remaining_seed_steps(rows) == 18_000
    assert progress.summary_line(rows, "full") == (
        "full: 1 of 3 experiments complete, 12 of 30 trials stored, 18,000 seed-steps to "
        "train (about 5.0 h on the CPU x, each experiment at the speed of its own stored groups "
        "there, else of those of its batch size and networks there or, scaled, on another "
        "CPU, else of the suite's)")
    assert progress.summary_line(rows[:1], "full") == (
        "full: 1 of 1 experiments complete, 10 of 10 trials stored, 0 seed-steps to train")


def test_each_cpu_model_gets_its_own_rate_fastest_first():
    slow = dict(CPU, cpu="slow")
    rows = [_row("a", 4, [{"trials": [0, 1], "device": CPU, "wall_time_s": 900.0},
                          {"trials": [2, 3], "device": slow, "wall_time_s": 3600.0}],
                 steps=900_000),
            _row("b", 0, [{"trials": [0], "device": GPU, "wall_time_s": 1.0}], steps=500)]
    fast, slower = progress.measured_rates(rows)
    assert (fast.model, fast.seed_steps_per_s, fast.groups) == ("x", 2000.0, 1)
    assert (slower.model, slower.seed_steps_per_s) == ("slow", 500.0)
    # Over both models together: 3.6M seed-steps in 4,500 s, a speed neither host ran at.
    assert progress.measured_rate(rows).seed_steps_per_s == pytest.approx(800.0)
    assert [r.model for r in progress.measured_rates(rows, "gpu")] == ["NVIDIA H100"]
    # 6 trials of 900k and 10 of 500 to go: 5,405,000 seed-steps, 0.75 h or 3.0 h.
    assert progress.summary_line(rows, "full").endswith(
        "5,405,000 seed-steps to train (about 0.8 h on the CPU x; 3.0 h on the CPU slow, each "
        "experiment at the speed of its own stored groups there, else of those of its batch "
        "size and networks there or, scaled, on another CPU, else of the suite's)")


def test_the_summary_line_lists_the_models_by_their_hours_for_what_remains():
    p, q = dict(CPU, cpu="p"), dict(CPU, cpu="q")
    # p ran four groups of a at 2000 seed-steps/s and one of b at 100; q one of a at 1000.
    a = _row("a", 10, [{"trials": [0, 1], "device": p, "wall_time_s": 1000.0}] * 4
             + [{"trials": [8, 9], "device": q, "wall_time_s": 2000.0}], steps=1_000_000)
    b = _row("b", 2, [{"trials": [0, 1], "device": p, "wall_time_s": 900.0}], steps=45_000)
    assert [r.model for r in progress.measured_rates([a, b])] == ["p", "q"]  # p pools faster
    # 8 trials of b to go: 360,000 seed-steps, at b's own 100/s on p, the suite's 1000 on q.
    assert progress.summary_line([a, b], "full").endswith(
        "360,000 seed-steps to train (about 0.1 h on the CPU q; 1.0 h on the CPU p, each "
        "experiment at the speed of its own stored groups there, else of those of its batch "
        "size and networks there or, scaled, on another CPU, else of the suite's)")


def test_the_evaluation_chapter_shows_every_experiment_of_the_full_profile():
    """Every declared experiment that is neither a pilot nor a bridge point is in the
    evaluation chapter's list, and so in the summary's progress table; so is every
    experiment a claim rests on."""
    from ddpg import book
    from ddpg.book import pilots
    from ddpg.experiments.registry import load_registry

    registry = load_registry()
    bridge = {p.experiment for points in registry.bridges.values() for p in points}
    others = (set(registry.names) - bridge - set(pilots.PILOTS + pilots.DEVIATION_PILOTS)
              - set(registry.book.pending))
    # sparse_k4_warmup100k is both Figure 5.9 and a pilot.
    assert set(book.EVALUATION_EXPERIMENTS) == others | {"sparse_k4_warmup100k"}
    assert not set(registry.book.pending) & set(book.EVALUATION_EXPERIMENTS)
    assert set(book.claim_experiments()) <= set(book.EVALUATION_EXPERIMENTS)
    assert len(set(book.EVALUATION_EXPERIMENTS)) == len(book.EVALUATION_EXPERIMENTS)
    # A remedy is shown beside the thesis's setting it changes, and no claim rests on it.
    assert set(book.REMEDIES) <= set(book.EVALUATION_EXPERIMENTS)
    assert not set(book.REMEDIES) & set(book.claim_experiments())


def test_status_book_lists_what_the_book_reads_and_adds_it_up(tmp_path, monkeypatch, capsys):
    from ddpg import book
    from ddpg.cli.main import main
    from ddpg.experiments.registry import load_registry

    monkeypatch.setenv("DDPG_RESULTS", str(tmp_path / "results"))  # nothing stored
    suites = progress.book_suites()
    pending = load_registry().book.pending
    assert suites["full"] == tuple(book.EVALUATION_EXPERIMENTS) + pending
    assert "pilot_swingup_no_critic_l2" in suites["pilot"] and "bridge_stock" in suites["pilot"]
    assert main(["status", "--book"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [line.split()[:2] for line in lines[2:-3]]
    assert rows == [[p, n] for p, names in suites.items() for n in names]
    n_full, n_pilot = len(suites["full"]), len(suites["pilot"])
    assert lines[-3].startswith(f"full: 0 of {n_full} experiments complete, 0 of {10 * n_full} "
                                "trials stored")
    assert lines[-2].startswith(f"pilot: 0 of {n_pilot} experiments complete")
    # Nothing stored: nothing to project the size from.
    assert lines[-1] == "results: 0.0 MB stored under the current configs; the limit is 100 MB"
    assert main(["status", "--book", "--profile", "full"]) == 2
    assert "--book chooses the experiments and profiles itself" in capsys.readouterr().err


def test_status_shows_the_book_and_whatever_else_is_stored_and_all_with_all(
        tmp_path, monkeypatch, capsys):
    from ddpg.experiments import store
    from ddpg.cli.main import main
    from ddpg.experiments.registry import load_registry

    monkeypatch.setenv("DDPG_RESULTS", str(tmp_path / "results"))
    registry = load_registry()
    suites = progress.book_suites(registry)
    book = {(p, n) for p, names in suites.items() for n in names}

    def listed(*args):
        """The (profile, experiment) rows shown; the summary lines ("full: ...") kept apart."""
        assert main(["status", *args]) == 0
        lines = capsys.readouterr().out.splitlines()[2:]
        listed.summaries = [line for line in lines if line.split()[0].endswith(":")]
        return [tuple(line.split()[:2]) for line in lines if line not in listed.summaries]

    assert set(listed()) == book
    # The summary lines add up the rows shown, not every declared experiment.
    assert listed.summaries[0].startswith(f"full: 0 of {len(suites['full'])} experiments")
    assert listed.summaries[1].startswith(f"pilot: 0 of {len(suites['pilot'])} experiments")
    # A run the book does not read, which failed: nothing stored, but it has a state.
    smoke_baseline = registry.resolve("baseline", "smoke")
    store.write_json_atomic(store.work_folder("smoke", "baseline") / "status.json",
                            {"state": "failed", "config_hash": smoke_baseline.config_hash,
                             "trials": [0, 1], "started": "2026-01-01T00:00:00+00:00"})
    shown = listed()
    assert set(shown) == book | {("smoke", "baseline")} and shown[0] == ("smoke", "baseline")
    assert listed.summaries[0].startswith("smoke: 0 of 1 experiments")
    assert len(listed("--all")) == len(registry.profiles) * len(registry.names)
    assert set(listed("--all", "--profile", "pilot")) == {("pilot", n) for n in registry.names}
    # --profile alone narrows the default to one profile: the book's runs there, and the
    # failed smoke run, but not every declared run (the bridge's points in full).
    assert set(listed("--profile", "full")) == {("full", n) for n in suites["full"]}
    assert set(listed("--profile", "smoke")) == {("smoke", "baseline")}
    with pytest.raises(SystemExit):  # argparse: --book and --all exclude each other
        main(["status", "--all", "--book"])
    assert "not allowed with argument" in capsys.readouterr().err


def test_status_reads_the_store_once_per_row_and_adds_up_the_same_inspection(
        monkeypatch, capsys, tiny_registry):
    from ddpg.experiments import store
    from ddpg.cli.main import main

    tiny = tiny_registry(TINY_YAML)  # status reads this experiments file and its store
    runner.run_experiment(tiny.resolve("tiny", "smoke"), trials=(1,), show_progress=False)
    inspected = []
    real_inspect = store.inspect
    monkeypatch.setattr(store, "inspect",
                        lambda experiment: inspected.append(experiment.name) or real_inspect(experiment))
    assert main(["status", "--all"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert inspected == ["tiny"]  # one row, one inspection: the summary reuses it
    assert "partial 1/2" in lines[2]
    assert lines[-1].startswith("smoke: 0 of 1 experiments complete, 1 of 2 trials stored, "
                                "600 seed-steps to train")


def test_the_results_size_is_projected_per_profile_at_each_experiments_size_per_trial():
    def row(stored, declared, size, keeps=True, networks=0):
        return Progress("x", "x", "partial" if stored else "not run", stored, declared, 1000,
                        (), size, keeps_networks=keeps, network_bytes=networks)

    # 1 MB per trial: 10 MB once complete; 0.5 MB per trial, complete: 5 MB; nothing
    # stored: 10 trials at the profile's mean of 7 MB over 12 trials. The pilot's small
    # trials do not lower the full profile's mean.
    full = [row(2, 10, 2_000_000), row(0, 10, 0), row(10, 10, 5_000_000)]
    pilot = [row(1, 4, 10_000)]
    assert progress.projected_bytes(full) == 10_000_000 + 5_833_333 + 5_000_000
    assert progress.projected_bytes(pilot) == 40_000
    assert progress.projected_bytes([row(0, 10, 0)]) is None
    # One that will keep no networks: the mean per trial less the networks' mean share
    # (here 0.3 of the 0.5 MB per trial of the stored ones).
    assert progress.projected_bytes([row(10, 10, 5_000_000, networks=3_000_000),
                                     row(0, 10, 0, keeps=False)]) == 5_000_000 + 2_000_000
    assert progress.size_line({"full": full, "pilot": pilot}) == (
        "results: 7.0 MB stored under the current configs, about 21 MB once every declared "
        "trial is (each experiment at its size per trial, or its profile's mean less the "
        "networks it will not keep); the limit is 100 MB")
    assert progress.size_line({"full": full, "pilot": [row(0, 4, 0)]}) == (
        "results: 7.0 MB stored under the current configs, about 21 MB once every declared "
        "trial is (each experiment at its size per trial, or its profile's mean less the "
        "networks it will not keep) and more for pilot "
        "(nothing stored there yet); the limit is 100 MB")
    assert progress.size_line({"full": [row(10, 10, 5_000_000)]}) == (
        "results: 5.0 MB stored under the current configs; the limit is 100 MB")
    assert progress.size_line({"full": [row(1, 200, 1_000_000)]}).endswith(
        "about 200 MB once every declared trial is (each experiment at its size per trial, "
        "or its profile's mean less the networks it will not keep); OVER the limit of 100 MB")


def test_the_profile_left_out_of_the_size_is_the_one_git_never_commits():
    """`status` leaves the book's fallback profile out of the committed size because
    .gitignore keeps its results out of the repository; if either moved, the size line
    would count results that never land, or miss ones that do."""
    import shutil
    import subprocess
    from pathlib import Path

    from ddpg.book.results import DEFAULT_PROFILE, FALLBACK_PROFILE

    root = Path(__file__).resolve().parents[2]
    if shutil.which("git") is None or not (root / ".git").exists():
        pytest.skip("needs the project's git work tree")

    def ignored(profile):
        path = f"results/{profile}/baseline/manifest.json"
        done = subprocess.run(["git", "check-ignore", "--no-index", "-q", path], cwd=root)
        assert done.returncode in (0, 1), done  # 128: git could not answer
        return done.returncode == 0

    assert ignored(FALLBACK_PROFILE)
    assert not ignored(DEFAULT_PROFILE) and not ignored("pilot")


# --- what to run next -------------------------------------------------------------------

def _cpu(model):
    return {"platform": "cpu", "device_kind": "cpu", "cpu": model, "cpu_count": "2"}


def _planned_row(name, groups, declared=10, steps=1000, shape=(), warmup=0):
    stored = sum(len(g["trials"]) for g in groups)
    return Progress(name, "x", "partial" if stored else "not run", stored, declared, steps,
                    tuple(groups), shape=shape, warmup_steps=warmup)


def test_the_learning_rate_counts_only_the_steps_after_the_warm_up_and_the_resume():
    # 1000 steps, the first 200 a warm-up: 2 trials, 10 s; then one resumed at 600.
    row = _planned_row("a", [{"trials": [0, 1], "device": _cpu("here"), "wall_time_s": 10.0},
                             {"trials": [2], "device": _cpu("here"), "wall_time_s": 4.0,
                              "resumed_from_step": 600}], warmup=200)
    rate = progress.measured_rate([row])
    assert rate.seed_steps_per_s == pytest.approx((2 * 1000 + 400) / 14.0)
    assert rate.learning_steps_per_s == pytest.approx((2 * 800 + 400) / 14.0)
    # A warm-up that covers the run leaves no learning step to rate.
    idle = _planned_row("b", [{"trials": [0], "device": _cpu("here"), "wall_time_s": 1.0}],
                        warmup=5000)
    assert progress.measured_rate([idle]).learning_steps_per_s is None
    assert idle.learning_steps == 0 and idle.remaining_learning_seed_steps == 0


def test_a_long_warm_up_is_priced_by_its_learning_steps_not_all_its_steps():
    # Of one shape: a 10%-warm-up experiment measured at 90 learning seed-steps/s (100
    # seed-steps/s), and one whose warm-up is half its run.
    short = _planned_row("short", [{"trials": [0, 1], "device": _cpu("here"),
                                    "wall_time_s": 20.0}], warmup=100)
    long = _planned_row("long", [], warmup=500)
    rate, _ = progress.rate_for(long, [short, long], "here")
    assert rate.learning_steps_per_s == pytest.approx(90.0)
    # 2 trials on 2 cores: 500 learning steps each at 45/s per core, not 1000 at 50/s.
    first = next(g for g in plan.plan([short, long], 2, "here", 2) if g.name == "long")
    assert (first.name, first.seconds) == ("long", pytest.approx(500 / 45.0))
    assert "1,000 of them after the warm-up, at 90 such seed-steps/s" in plan.describe(first, "full")
    # 8 trials of short's 900 learning steps to go and 10 of long's 500.
    assert progress.hours_left([short, long], "here") == pytest.approx(
        (8 * 900 + 10 * 500) / 90.0 / 3600)
    # Where the rate has no learning part, every step counts, at the seed-step rate.
    assert plan.group_seconds(2, 1000, Rate(100.0, 1, "cpu"), 2, warmup_steps=500) == (
        pytest.approx(20.0))
    assert plan.group_seconds(2, 1000, Rate(100.0, 1, "cpu", None, 90.0), 2,
                              warmup_steps=500) == pytest.approx(500 / 45.0)


def test_the_missing_trials_are_cut_into_the_same_consecutive_groups_each_time():
    row = _planned_row("a", [{"trials": [0, 1]}, {"trials": [4]}], declared=8)
    assert plan.missing_trials(row) == (2, 3, 5, 6, 7)
    assert plan.chunks(plan.missing_trials(row), 2) == [(2, 3), (5, 6), (7,)]
    assert plan.chunks((), 2) == []
    with pytest.raises(ValueError, match="--group: must be a whole number >= 1, got 0"):
        plan.chunks((1,), 0)


def test_a_group_takes_as_long_as_its_fullest_device():
    rate = Rate(1000.0, 1, "cpu")  # over 2 devices: 500 seed-steps/s each
    assert plan.group_seconds(2, 1000, rate, 2) == pytest.approx(2.0)
    assert plan.group_seconds(1, 1000, rate, 2) == pytest.approx(2.0)  # one core idles
    assert plan.group_seconds(3, 1000, rate, 2) == pytest.approx(4.0)  # a third seed after
    assert plan.group_seconds(3, 1000, rate, 1) == pytest.approx(3.0)


def test_the_rate_is_the_experiments_own_on_this_cpu_else_the_suites_else_the_slowest():
    own = _planned_row("a", [{"trials": [0, 1], "device": _cpu("here"), "wall_time_s": 1.0},
                     {"trials": [2, 3], "device": _cpu("slow"), "wall_time_s": 8.0}])
    other = _planned_row("b", [{"trials": [0, 1], "device": _cpu("here"), "wall_time_s": 4.0}])
    fresh = _planned_row("c", [])
    rows = [own, other, fresh]
    rate, source = progress.rate_for(own, rows, "here")
    assert rate.seed_steps_per_s == 2000.0 and source == "a's own groups on this CPU"
    rate, source = progress.rate_for(fresh, rows, "here")  # 4000 seed-steps in 5 s
    assert rate.seed_steps_per_s == 800.0 and source.startswith("the suite's groups on this CPU")
    # On a CPU that ran nothing: the slowest model's rate, never the fastest.
    rate, source = progress.rate_for(fresh, rows, "new")
    assert (rate.model, rate.seed_steps_per_s) == ("slow", 250.0) and "slowest" in source
    assert progress.rate_for(fresh, [fresh], "here") == (None, "no stored group")


def _two_shapes(fresh_steps=1000):
    """A batch-32 experiment at 2000 seed-steps/s, a batch-256 one at 125 (1000 seed-steps
    in 8 s), and a batch-256 one not run yet, of `fresh_steps` steps per trial."""
    big, small = (("batch_size", 256),), (("batch_size", 32),)
    fast = _planned_row("fast", [{"trials": [0, 1], "device": _cpu("here"), "wall_time_s": 1.0}],
                        shape=small)
    slow = _planned_row("slow", [{"trials": [0, 1], "device": _cpu("here"), "wall_time_s": 8.0}],
                        steps=500, shape=big)
    return fast, slow, _planned_row("fresh", [], steps=fresh_steps, shape=big)


def test_an_experiment_not_run_yet_is_rated_by_those_of_its_shape_in_any_profile():
    fast, slow, fresh = _two_shapes()
    # Of its shape, in another profile (`known`): 1000 seed-steps in 8 s, not the pooled rate.
    rate, source = progress.rate_for(fresh, [fast, fresh], "here", known=(slow,))
    assert rate.seed_steps_per_s == 125.0 and "of its batch size and networks" in source
    # None of its shape on this CPU: the suite's, and the words say it is pooled.
    rate, source = progress.rate_for(fresh, [fast, fresh], "here")
    assert rate.seed_steps_per_s == 2000.0 and "of every batch size" in source
    assert plan.plan([fresh], 2, "here", 2, known=(slow,))[0].seconds == pytest.approx(
        plan.group_seconds(2, 1000, Rate(125.0, 1, "cpu"), 2))


def test_a_variant_benchmarked_beside_the_reference_is_rated_at_its_measured_ratio(
        tmp_path, monkeypatch):
    from ddpg.experiments import throughput

    fast, slow, fresh = _two_shapes()
    reference = dataclasses.replace(fast, name="reference")
    variant = dataclasses.replace(fresh, name="variant")
    monkeypatch.setattr(throughput, "RESULTS", tmp_path)
    (tmp_path / "variants_cpu_here.json").write_text(json.dumps({
        "reference": "reference", "device": _cpu("here"), "finished": "2026-12-23T00:00:00",
        "seed_steps_per_s": {"reference": 400.0, "variant": 100.0}}))
    # The reference's shape runs at 2000 seed-steps/s here; the variant at a quarter of it,
    # whatever its own shape's pool (125) says.
    rate, source = progress.rate_for(variant, [reference, variant], "here", known=(slow,))
    assert rate.seed_steps_per_s == pytest.approx(500.0) and "times 0.25" in source
    # On another CPU model the record says nothing.
    assert progress.rate_for(variant, [reference, variant], "there", known=(slow,))[1] != source
    # An experiment with groups of its own keeps its own rate.
    assert "own groups" in progress.rate_for(reference, [reference, variant], "here")[1]


def test_the_summary_line_prices_each_experiment_at_the_speed_of_its_shape():
    fast, slow, fresh = _two_shapes(fresh_steps=1_000_000)
    left = fresh.remaining_seed_steps + fast.remaining_seed_steps
    # Pooled, fresh would go at 2000 seed-steps/s; of its shape (known), at 125.
    expected = (fast.remaining_seed_steps / 2000.0 + fresh.remaining_seed_steps / 125.0) / 3600
    assert progress.hours_left([fast, fresh], "here", (slow,)) == pytest.approx(expected)
    assert progress.hours_left([fast, fresh], "here") == pytest.approx(left / 2000.0 / 3600)
    assert "(about 22.2 h on the CPU here," in progress.summary_line([fast, fresh], "full", (slow,))
    with pytest.raises(ValueError, match="rows: no stored group on any CPU, so fresh's"):
        progress.hours_left([fresh], "here")


def test_the_cost_shape_names_what_sets_the_work_per_step_and_nothing_else():
    registry = load_registry()
    shape = dict(progress.cost_shape(registry.resolve("baseline", "full")))
    assert shape["batch_size"] == 32 and shape["algorithm"] == "ddpg"
    # A reward or a warm-up changes what is learned, not the compute: one shape.
    assert (progress.cost_shape(registry.resolve("sparse_k4_warmup50k", "full"))
            == progress.cost_shape(registry.resolve("baseline", "full")))
    assert dict(progress.cost_shape(registry.resolve("sb3_defaults", "full")))["batch_size"] == 256
    assert dict(progress.cost_shape(registry.resolve("dqn", "full")))["algorithm"] == "dqn"


def test_the_plan_keeps_the_suites_order_and_stops_at_the_first_group_that_does_not_fit():
    done = _planned_row("a", [{"trials": list(range(4)), "device": _cpu("here"), "wall_time_s": 4.0}],
                declared=4)
    rows = [_planned_row("b", [], declared=5), done, _planned_row("c", [], declared=2, steps=100)]
    groups = plan.plan(rows, 2, "here", 2)  # the suite's rate: 1000 seed-steps/s
    assert [(g.name, g.trials) for g in groups] == [
        ("b", (0, 1)), ("b", (2, 3)), ("b", (4,)), ("c", (0, 1))]
    assert [g.seconds for g in groups] == pytest.approx([2.0, 2.0, 2.0, 0.2])
    assert groups[0].seed_steps == 2000
    assert plan.fitting(groups, 4.5) == groups[:2]  # not the small one after the third
    busy = [dataclasses.replace(groups[0], busy=(0,))] + groups[1:]
    assert plan.fitting(busy, 4.5) == groups[1:]  # a group being run elsewhere is passed over
    assert "about 0 min at 1,000 seed-steps/s, the suite's groups on this CPU" in \
        plan.describe(groups[0], "full")
    assert plan.describe(busy[0], "full") == (
        "python -m ddpg run b --profile full --trials 0-1  (being run now: trials 0)")
    unknown = plan.plan([_planned_row("d", [], declared=1)], 2, "here", 2)
    assert unknown[0].seconds is None and plan.fitting(unknown, 1e9) == []
    off_the_cpu = plan.plan(rows, 2, None, 1)  # an accelerator: groups, but no estimates
    assert len(off_the_cpu) == 4 and {g.seconds for g in off_the_cpu} == {None}
    assert off_the_cpu[0].rate_source == "estimates are for the CPU only"


def test_plan_runs_what_fits_passes_over_a_running_group_and_stops_at_an_unknown_time(
        tiny_registry, capsys):
    from ddpg.cli.main import main

    tiny = tiny_registry(TINY_YAML)
    experiment = tiny.resolve("tiny", "smoke")
    # Nothing stored: no rate, so with a time limit nothing may start.
    assert main(["plan", "tiny", "--profile", "smoke", "--hours", "1", "--run"]) == 0
    out = capsys.readouterr().out
    assert "stopped before tiny trials 0-1: its time is unknown" in out
    assert store.inspect(experiment).result is None
    # Trial 1 is being run by another process: the plan runs trial 0 alone.
    with trial_ranges.trial_locks(store.locks_folder(experiment), (1,), "x"):
        assert trial_ranges.trials_being_run(store.locks_folder(experiment), (0, 1)) == (1,)
        assert main(["plan", "tiny", "--profile", "smoke", "--group", "1", "--run"]) == 0
    out = capsys.readouterr().out
    assert "--trials 1  (being run now: trials 1)" in out
    assert store.inspect(experiment).result.trials == (0,)
    assert out.splitlines()[-1].startswith("smoke: 0 of 1 experiments complete, 1 of 2 trials")
    assert trial_ranges.trials_being_run(store.locks_folder(experiment), (0, 1)) == ()  # the locks are dropped
    # Trial 0's group gives the estimate for trial 1: twice its wall time, since one seed
    # has the use of one of the two devices the rate was measured over. (The hours are
    # ample for a loaded machine's compile.)
    assert main(["plan", "tiny", "--profile", "smoke", "--hours", "100"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].startswith("  1. python -m ddpg run tiny --profile smoke --trials 1  (600 "
                             "seed-steps, about ") and "tiny's own groups on this CPU" in out[1]
    assert out[-1].startswith("within 100 h: 1 group(s) (1), about ")
    # Run, it reports its group's wall time against that estimate: the pace the groups
    # after it would be priced at.
    assert main(["plan", "tiny", "--profile", "smoke", "--hours", "100", "--run"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^tiny trials 1: \d+ min against an estimate of \d+ \(x[\d.]+\); the "
                     r"groups after it are priced at x[\d.]+, the slowest ratio of this run$",
                     out, re.M), out
    assert store.inspect(experiment).result.trials == (0, 1)
    assert main(["plan", "nothing*", "--profile", "smoke"]) == 2
    assert "no declared experiment matches 'nothing*'; declared: tiny" in capsys.readouterr().err


def test_production_rates_are_per_compute_shape_and_processor_model():
    small, large = (("algorithm", "ddpg"), ("batch_size", 32), ("actor_hidden", (400, 300))), \
        (("algorithm", "ddpg"), ("batch_size", 256))
    rows = [_planned_row("a", [{"trials": [0, 1], "device": _cpu("here"), "wall_time_s": 1.0},
                               {"trials": [2, 3], "device": _cpu("slow"), "wall_time_s": 8.0}],
                         shape=small),
            _planned_row("b", [{"trials": [0, 1], "device": _cpu("here"), "wall_time_s": 3.0}],
                         shape=small),
            _planned_row("c", [{"trials": [0, 1], "device": _cpu("slow"), "wall_time_s": 20.0}],
                         shape=large),
            _planned_row("d", [], shape=large)]
    table = progress.production_rates(rows)
    assert [(shape, r.model, round(r.seed_steps_per_s), r.groups, names)
            for shape, r, names in table] == [
        (small, "here", 1000, 2, ("a", "b")),   # 4,000 seed-steps in 4 s
        (small, "slow", 250, 1, ("a",)),
        (large, "slow", 100, 1, ("c",))]
    assert progress.shape_label(small) == "ddpg, batch_size 32, actor_hidden 400-300"


def test_a_run_prices_the_groups_to_come_at_the_slowest_pace_of_its_own():
    pace = plan.Pace()
    first = plan.Group("a", (0, 1), 1000, 100.0, Rate(20.0, 1, "cpu"), "pooled")
    later = dataclasses.replace(first, trials=(2, 3), seconds=200.0)
    assert pace.seconds(later) == 200.0  # nothing run yet: the stored estimate
    assert pace.observe(first, {"wall_time_s": 50.0, "resumed_from_step": 0}) == 0.5
    assert pace.seconds(later) == 100.0  # this host runs at half the estimate
    # A resumed group ran only what its checkpoint had left: it says nothing of the pace.
    assert pace.observe(first, {"wall_time_s": 5.0, "resumed_from_step": 400}) is None
    assert pace.observe(first, {"wall_time_s": 80.0, "resumed_from_step": 0}) == 0.8
    assert pace.factor == 0.8 and pace.seconds(later) == pytest.approx(160.0)
    unknown = dataclasses.replace(first, seconds=None)
    assert pace.observe(unknown, {"wall_time_s": 1.0}) is None and pace.seconds(unknown) is None


def test_a_plan_counts_a_group_at_the_pace_of_the_slowest_group_it_pools():
    # Two groups of 2 x 1000 steps (200 of them a warm-up) on one model name: one host ran
    # it in 10 s, another in 30 s.
    here = _cpu("here")
    row = _planned_row("a", [{"trials": [0, 1], "device": here, "wall_time_s": 10.0},
                             {"trials": [2, 3], "device": here, "wall_time_s": 30.0}],
                       declared=6, warmup=200)
    rate = progress.measured_rate([row])
    assert rate.seed_steps_per_s == pytest.approx(4000 / 40.0)
    assert rate.slowest_seed_steps_per_s == pytest.approx(2000 / 30.0)
    assert rate.slowest_learning_steps_per_s == pytest.approx(1600 / 30.0)
    slow = rate.at_slowest()
    assert (slow.seed_steps_per_s, slow.learning_steps_per_s, slow.groups) == (
        rate.slowest_seed_steps_per_s, rate.slowest_learning_steps_per_s, 2)
    assert slow.at_slowest() == slow
    (group,) = plan.plan([row], 2, "here", 2)
    assert group.seconds == pytest.approx(20.0)  # 3,200 learning seed-steps at 160/s
    assert group.slowest_seconds == pytest.approx(30.0) and group.planned_seconds == group.slowest_seconds
    assert plan.fitting([group], 25.0) == [] and plan.fitting([group], 30.0) == [group]
    assert "about 0 min" in plan.describe(group, "full")
    assert "the pace of the slowest of those 2 groups" in plan.describe(group, "full")
    # One group, or groups alike: the estimate is the plan, and nothing more is said.
    (alike,) = plan.plan([_planned_row("b", [{"trials": t, "device": here, "wall_time_s": 10.0}
                                             for t in ([0, 1], [2, 3])], declared=6)], 2, "here", 2)
    assert alike.planned_seconds == pytest.approx(alike.seconds)
    assert "slowest" not in plan.describe(alike, "full")
    # A run prices its first group as planned; once one has counted, at its own pace.
    pace = plan.Pace()
    assert pace.seconds(group) == pytest.approx(30.0)
    pace.observe(group, {"wall_time_s": 10.0})
    assert pace.seconds(group) == pytest.approx(10.0)
    # A row priced by the suite's groups of every shape: the slowest of those is slow for
    # its own shape, so the plan is the pooled estimate.
    other = _planned_row("c", [], declared=2, shape=(("batch_size", 256),))
    suite_rate, source = progress.rate_for(other, [row, other], "here")
    assert source.startswith("the suite's groups on this CPU")
    assert suite_rate.slowest_seed_steps_per_s is None
    assert suite_rate.at_slowest().seed_steps_per_s == suite_rate.seed_steps_per_s


def test_a_shape_run_only_on_another_cpu_is_priced_there_scaled_by_the_two_cpus_worst_ratio():
    small, mid, big = (("batch_size", 32),), (("batch_size", 64),), (("batch_size", 256),)

    def row(name, shape, *runs):  # runs: (model, wall seconds) of 2 trials x 1000 steps
        return _planned_row(name, [{"trials": [2 * i, 2 * i + 1], "device": _cpu(model),
                                    "wall_time_s": wall} for i, (model, wall) in enumerate(runs)],
                            shape=shape)

    # This CPU ("here") ran batch 32 at half the other's speed and batch 64 at 0.8 of it;
    # batch 256 ran only there, at 400 seed-steps/s.
    rows = [row("a", small, ("here", 2.0), ("there", 1.0)),
            row("b", mid, ("here", 2.5), ("there", 2.0)),
            row("c", big, ("there", 5.0)), _planned_row("fresh", [], shape=big)]
    assert progress.model_ratio(rows, "here", "there") == (pytest.approx(0.5), 2)
    assert progress.model_ratio(rows, "here", "nowhere") is None
    rate, source = progress.rate_for(rows[-1], rows, "here")
    assert (rate.model, rate.seed_steps_per_s) == ("here", pytest.approx(200.0))
    assert "on there, times 0.50" in source and "2 shape(s) both ran" in source
    # Not the pooled rate of this CPU's other shapes (4000 seed-steps in 4.5 s).
    assert progress.measured_rate(rows, "cpu", "here").seed_steps_per_s == pytest.approx(4000 / 4.5)
    # Where this CPU ran nothing to compare by: the slowest CPU that ran the suite.
    rate, source = progress.rate_for(rows[-1], rows[2:], "here")
    assert source == "the suite's groups on the slowest CPU that ran them (there)"


def test_a_cpu_named_by_its_vendor_line_alone_is_told_apart_by_family_and_model():
    from ddpg.experiments.manifest import cpu_model

    def info(family, model):
        return (f"processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: {family}\n"
                f"model\t\t: {model}\nmodel name\t: AMD EPYC\n\nprocessor\t: 1\n"
                f"cpu family\t: 99\nmodel\t\t: 9\nmodel name\t: other\n")

    assert cpu_model(info(26, 2)) == "AMD EPYC (family 26, model 2)"
    assert cpu_model(info(26, 2)) != cpu_model(info(25, 1))
    assert cpu_model("model name\t: Apple M2\n") == "Apple M2"  # no numbers: the name alone
