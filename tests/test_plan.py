"""What to run next and what fits in the time left (`ddpg.plan`, `python -m ddpg plan`)."""
import dataclasses

import pytest

from ddpg import plan, store
from ddpg.progress import Progress, Rate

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


def _cpu(model):
    return {"platform": "cpu", "device_kind": "cpu", "cpu": model, "cpu_count": "2"}


def _row(name, groups, declared=10, steps=1000):
    stored = sum(len(g["trials"]) for g in groups)
    return Progress(name, "x", "partial" if stored else "not run", stored, declared, steps,
                    tuple(groups))


def test_the_missing_trials_are_cut_into_the_same_consecutive_groups_each_time():
    row = _row("a", [{"trials": [0, 1]}, {"trials": [4]}], declared=8)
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
    own = _row("a", [{"trials": [0, 1], "device": _cpu("here"), "wall_time_s": 1.0},
                     {"trials": [2, 3], "device": _cpu("slow"), "wall_time_s": 8.0}])
    other = _row("b", [{"trials": [0, 1], "device": _cpu("here"), "wall_time_s": 4.0}])
    fresh = _row("c", [])
    rows = [own, other, fresh]
    rate, source = plan.rate_for(own, rows, "here")
    assert rate.seed_steps_per_s == 2000.0 and source == "a's own groups on this CPU"
    rate, source = plan.rate_for(fresh, rows, "here")  # 4000 seed-steps in 5 s
    assert rate.seed_steps_per_s == 800.0 and source == "the suite's groups on this CPU"
    # On a CPU that ran nothing: the slowest model's rate, never the fastest.
    rate, source = plan.rate_for(fresh, rows, "new")
    assert (rate.model, rate.seed_steps_per_s) == ("slow", 250.0) and "slowest" in source
    assert plan.rate_for(fresh, [fresh], "here") == (None, "no stored group")


def test_the_plan_keeps_the_suites_order_and_stops_at_the_first_group_that_does_not_fit():
    done = _row("a", [{"trials": list(range(4)), "device": _cpu("here"), "wall_time_s": 4.0}],
                declared=4)
    rows = [_row("b", [], declared=5), done, _row("c", [], declared=2, steps=100)]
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
    unknown = plan.plan([_row("d", [], declared=1)], 2, "here", 2)
    assert unknown[0].seconds is None and plan.fitting(unknown, 1e9) == []


def test_plan_runs_what_fits_passes_over_a_running_group_and_stops_at_an_unknown_time(
        tiny_registry, capsys):
    from ddpg.cli import main

    tiny = tiny_registry(TINY_YAML)
    experiment = tiny.resolve("tiny", "smoke")
    # Nothing stored: no rate, so with a time limit nothing may start.
    assert main(["plan", "tiny", "--profile", "smoke", "--hours", "1", "--run"]) == 0
    out = capsys.readouterr().out
    assert "stopped before tiny trials 0-1: its time is unknown" in out
    assert store.inspect(experiment).result is None
    # Trial 1 is being run by another process: the plan runs trial 0 alone.
    with store.trial_locks(experiment, (1,)):
        assert store.trials_being_run(experiment, (0, 1)) == (1,)
        assert main(["plan", "tiny", "--profile", "smoke", "--group", "1", "--run"]) == 0
    out = capsys.readouterr().out
    assert "--trials 1  (being run now: trials 1)" in out
    assert store.inspect(experiment).result.trials == (0,)
    assert out.splitlines()[-1].startswith("smoke: 0 of 1 experiments complete, 1 of 2 trials")
    assert store.trials_being_run(experiment, (0, 1)) == ()  # the locks are dropped
    # Trial 0's group gives the estimate for trial 1: twice its wall time, since one seed
    # has the use of one of the two devices the rate was measured over. (The hours are
    # ample for a loaded machine's compile.)
    assert main(["plan", "tiny", "--profile", "smoke", "--hours", "100"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].startswith("  1. python -m ddpg run tiny --profile smoke --trials 1  (600 "
                             "seed-steps, about ") and "tiny's own groups on this CPU" in out[1]
    assert out[-1].startswith("within 100 h: 1 group(s) (1), about ")
    assert main(["plan", "nothing*", "--profile", "smoke"]) == 2
    assert "no declared experiment matches 'nothing*'; declared: tiny" in capsys.readouterr().err
