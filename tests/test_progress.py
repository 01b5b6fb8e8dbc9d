"""How far a profile's experiments have come (`ddpg.progress`)."""
import pytest

from ddpg import progress, runner
from ddpg.progress import Progress

TINY_YAML = """
profiles:
  smoke: {seeds: 2, steps: 600, eval_every: 200, eval_episodes: 1}
experiments:
  tiny:
    figure: "test"
    algorithm: ddpg
    overrides: {actor_hidden: [8, 8], critic_hidden: [8, 8], batch_size: 4,
                replay_capacity: 100, warmup_steps: 20}
    task: {episode_length: 20}
    budget: 600
"""

CPU = {"platform": "cpu", "device_kind": "cpu", "cpu": "x", "cpu_count": "2"}
GPU = {"platform": "gpu", "device_kind": "NVIDIA H100"}


def test_a_partial_result_counts_its_trials_and_a_stale_one_none(tiny_registry, monkeypatch):
    from ddpg import registry as registry_module

    tiny = tiny_registry(TINY_YAML)
    assert progress.suite_progress(["tiny"], "smoke", tiny) == [
        Progress("tiny", "test", "not run", 0, 2, 600)]
    runner.run_experiment(tiny.resolve("tiny", "smoke"), trials=(1,), show_progress=False)
    (row,) = progress.suite_progress(["tiny"], "smoke", tiny)
    assert (row.state, row.trials_stored, row.remaining_seed_steps, row.complete) == (
        "partial", 1, 600, False)
    (group,) = row.groups
    assert group["trials"] == [1] and group["device"]["platform"] == "cpu"
    rate = progress.measured_rate([row])
    assert rate.groups == 1 and rate.seed_steps_per_s == pytest.approx(600 / group["wall_time_s"])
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


def test_the_summary_line_adds_up_the_rows_it_is_given():
    group = {"trials": [0, 1], "device": CPU, "wall_time_s": 2000.0}
    rows = [_row("a", 10, [group] * 5), _row("b", 2, [group]), _row("c", 0, [])]
    # 8 + 10 trials of 1000 steps to go, at (5 + 1) * 2000 seed-steps per 12,000 s.
    assert progress.remaining_seed_steps(rows) == 18_000
    assert progress.summary_line(rows, "full") == (
        "full: 1 of 3 experiments complete, 12 of 30 trials stored, 18,000 seed-steps to "
        "train (about 5.0 h at the 1 seed-steps/s that 6 stored group(s) ran at on the CPU x)")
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
        "5,405,000 seed-steps to train (about 0.8 h at the 2,000 seed-steps/s that 1 stored "
        "group(s) ran at on the CPU x; 3.0 h at the 500 seed-steps/s that 1 stored group(s) "
        "ran at on the CPU slow)")


def test_the_evaluation_chapter_shows_every_experiment_of_the_full_profile():
    """Every declared experiment that is neither a pilot nor a bridge point is in the
    evaluation chapter's list, and so in the summary's progress table; so is every
    experiment a claim rests on."""
    from ddpg import book
    from ddpg import book_fidelity as fid
    from ddpg.experiments import load_registry

    registry = load_registry()
    bridge = {p.experiment for points in registry.bridges.values() for p in points}
    others = set(registry.names) - bridge - set(fid.PILOTS + fid.DEVIATION_PILOTS)
    # sparse_k4_warmup100k is both Figure 5.9 and a pilot.
    assert set(book.EVALUATION_EXPERIMENTS) == others | {"sparse_k4_warmup100k"}
    assert set(book.claim_experiments()) <= set(book.EVALUATION_EXPERIMENTS)
    assert len(set(book.EVALUATION_EXPERIMENTS)) == len(book.EVALUATION_EXPERIMENTS)


def test_status_book_lists_what_the_book_reads_and_adds_it_up(tmp_path, monkeypatch, capsys):
    from ddpg import book
    from ddpg.cli import main

    monkeypatch.setenv("DDPG_RESULTS", str(tmp_path / "results"))  # nothing stored
    suites = progress.book_suites()
    assert suites["full"] == tuple(book.EVALUATION_EXPERIMENTS)
    assert "pilot_swingup_no_critic_l2" in suites["pilot"] and "bridge_stock" in suites["pilot"]
    assert main(["status", "--book"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [line.split()[:2] for line in lines[2:-2]]
    assert rows == [[p, n] for p, names in suites.items() for n in names]
    n_full, n_pilot = len(suites["full"]), len(suites["pilot"])
    assert lines[-2].startswith(f"full: 0 of {n_full} experiments complete, 0 of {10 * n_full} "
                                "trials stored")
    assert lines[-1].startswith(f"pilot: 0 of {n_pilot} experiments complete")
    assert main(["status", "--book", "--profile", "full"]) == 2
    assert "--book chooses the experiments and profiles itself" in capsys.readouterr().err


def test_status_shows_the_book_and_whatever_else_is_stored_and_all_with_all(
        tmp_path, monkeypatch, capsys):
    from ddpg import store
    from ddpg.cli import main
    from ddpg.registry import load_registry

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
    assert set(listed("--profile", "pilot")) == {("pilot", n) for n in registry.names}
    with pytest.raises(SystemExit):  # argparse: --book and --all exclude each other
        main(["status", "--all", "--book"])
    assert "not allowed with argument" in capsys.readouterr().err


def test_status_reads_the_store_once_per_row_and_adds_up_the_same_inspection(
        monkeypatch, capsys, tiny_registry):
    from ddpg import store
    from ddpg.cli import main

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
