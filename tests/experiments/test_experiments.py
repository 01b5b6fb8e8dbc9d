"""Declared experiments, the results store, resumable runs and submitit jobs."""
import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import tiny_yaml
from ddpg.agents.config import DDPGConfig
from ddpg.experiments import jobs, runner, status, store
from ddpg.experiments.loading import ExperimentNotRun, load_policy, run_or_load
from ddpg.experiments.registry import Registry, load_registry

REQUIRED = {"baseline": "5.1", "batch_norm_canonical": "5.3", "batch_norm_ddpg_paper": "5.3",
            "no_target_network": "5.4", "no_replay": "5.5", "sparse_k1_warmup10k": "5.6",
            "sparse_k4_warmup10k": "5.7", "sparse_k4_warmup50k": "5.8",
            "sparse_k4_warmup100k": "5.9", "dqn": "DQN"}

TINY_YAML = tiny_yaml(seeds=2, steps=2000, eval_every=100, hidden=16, batch_size=8,
                      replay_capacity=500, warmup_steps=50, episode_length=50, dqn=True)


@pytest.fixture
def tiny(tiny_registry):
    return tiny_registry(TINY_YAML)


def test_every_thesis_experiment_is_declared_and_resolves_in_every_profile():
    registry = load_registry()
    assert set(REQUIRED) <= set(registry.names)
    for name, figure in REQUIRED.items():
        for profile in ("smoke", "full"):
            experiment = registry.resolve(name, profile)
            assert figure in experiment.figure
    smoke, full = registry.resolve("baseline", "smoke"), registry.resolve("baseline", "full")
    assert len(smoke.run.seeds) == 2 and len(full.run.seeds) == 10
    # A profile changes seeds, steps and evaluation, never the algorithm.
    assert smoke.agent == full.agent and smoke.task == full.task
    sparse = registry.resolve("sparse_k4_warmup100k", "full")
    assert sparse.agent.warmup_steps == 100_000 and sparse.task.reward_params["magnitude"] == 4.0
    assert registry.resolve("no_target_network", "full").agent.target_update_rate == 1.0
    assert registry.resolve("no_replay", "full").agent.use_replay is False
    assert registry.resolve("dqn", "full").algorithm == "dqn"


def test_any_changed_field_changes_the_hash():
    experiment = load_registry().resolve("baseline", "smoke")
    base = experiment.config_hash
    changed = []
    for f in dataclasses.fields(experiment.agent):
        value = getattr(experiment.agent, f.name)
        special = {"batch_norm": "canonical", "noise": "none", "warmup_policy": "uniform",
                   "critic_action_layer": 0, "time_limit": "bootstrap",
                   "critic_activation": "leaky_relu", "replay_sampling": "prioritized"}
        if f.name in special:
            new = special[f.name]
        elif isinstance(value, bool):
            new = not value
        elif isinstance(value, tuple):
            new = value + (8,)
        elif isinstance(value, int):
            new = value + 1
        else:
            new = value * 0.5 if value else 0.1
        # The heads sit on the shared layer: a head's weight changes only a shared_phi agent.
        needs = {"shared_phi": True} if f.name.endswith("_head_weight") else {}
        changed.append(dataclasses.replace(
            experiment, agent=dataclasses.replace(experiment.agent, **{f.name: new}, **needs)))
    changed.append(dataclasses.replace(experiment, task=dataclasses.replace(
        experiment.task, reward_params={"shift": -0.1})))
    changed.append(dataclasses.replace(experiment, task=dataclasses.replace(
        experiment.task, episode_length=500)))
    changed.append(dataclasses.replace(experiment, task=dataclasses.replace(
        experiment.task, control_timestep=0.05)))
    changed.append(dataclasses.replace(experiment, run=dataclasses.replace(
        experiment.run, seeds=(0, 2))))
    changed.append(dataclasses.replace(experiment, run=dataclasses.replace(
        experiment.run, total_steps=6000)))
    hashes = {c.config_hash for c in changed}
    assert base not in hashes and len(hashes) == len(changed)
    assert dataclasses.replace(experiment, title="another title").config_hash == base


@pytest.mark.parametrize("edit,message", [
    (lambda y: y.replace("batch_size: 8,", "batchsize: 8,", 1),
     r"experiment 'tiny': overrides: DDPGConfig: unknown field 'batchsize' \(did you mean "),
    (lambda y: y.replace("figure: \"test\"\n    algorithm: ddpg", "figur: \"test\"\n    algorithm: ddpg"),
     "experiment 'tiny': unknown field 'figur'; allowed: figure, title"),
    (lambda y: y.replace("batch_size: 8,", "batch_size: '8',", 1),
     "experiment 'tiny': overrides: batch_size: must be of type int, got the string '8'"),
    (lambda y: y.replace("warmup_steps: 50}", "warmup_steps: 5.5}", 1),
     "experiment 'tiny': overrides: warmup_steps: must be an integer, got 5.5"),
    (lambda y: y.replace("task: {episode_length: 50}", "task: {episode_lenght: 50}", 1),
     "experiment 'tiny': task: unknown field 'episode_lenght'; allowed: reward"),
    (lambda y: y.replace("task: {episode_length: 50}", "task: {reward: dense}", 1),
     "experiment 'tiny': task: reward: unknown name 'dense'"),
    (lambda y: y.replace("eval_every: 100,", "eval_every: 30,"),
     "experiment 'tiny' in profile 'smoke': eval_every: must be a multiple of episode_length"),
    (lambda y: y.replace("seeds: 2,", "seeds: two,"),
     "profile 'smoke': seeds: must be an integer >= 1, got 'two'"),
    (lambda y: y.replace("budget: 2000\n  tiny_dqn", "budget: -1\n  tiny_dqn"),
     "experiment 'tiny': budget: must be an integer >= 1"),
    (lambda y: y + "bridges:\n  b: {stock: nope, budget: 2000, changes: {x: {overrides: {batch_size: 4}}}}\n",
     "bridge 'b': stock: unknown experiment 'nope'; allowed: tiny, tiny_dqn"),
    (lambda y: y + "bridges:\n  b: {stock: tiny, budget: 2000, changes: {x: {overides: {}}}}\n",
     "bridge 'b': changes: x: needs overrides and/or task"),
    (lambda y: y + "bridges:\n  b: {stock: tiny, budget: 2000, changes: {x: {overrides: {batchsize: 4}}}}\n",
     "experiment 'b_thesis': overrides: DDPGConfig: unknown field 'batchsize'"),
    (lambda y: y + "bridges:\n  b: {stock: tiny, budget: 2000, changes: {x: {overrides: "
               "{batch_size: 4}}}, pairs: [[x, y]]}\n",
     r"bridge 'b': pairs: each pair must name two different changes of x; got \['x', 'y'\]"),
    (lambda y: y + "extras: {}\n", "needs the top-level keys profiles and experiments"),
    (lambda y: y + "  broken: [1, 2\n", "not valid YAML"),
])
def test_bad_experiments_file_names_file_experiment_and_field(tmp_path, edit, message):
    path = tmp_path / "experiments.yaml"
    path.write_text(edit(TINY_YAML))
    with pytest.raises(ValueError, match=message) as info:
        Registry(path)
    assert str(path) in str(info.value)


SETTING_YAML = """
profiles:
  smoke: {seeds: 2, steps: 1000, eval_every: 1000, eval_episodes: 1}
  measured: {seeds: 2, steps: 1000, eval_every: 1000, eval_episodes: 1, literal: true}
experiments:
  pilot:
    figure: "pilot"
    algorithm: ddpg
    overrides: {critic_weight_decay: 0.0}
    task: {reward: handcrafted, reward_params: {spin_cost: 0.03}, control_timestep: 0.05,
           episode_length: 200}
    budget: 1000
  plain: {figure: "5.1", algorithm: ddpg, task: {reward: handcrafted}, budget: 1000}
  shifted:
    figure: "5.1"
    algorithm: ddpg
    overrides: {critic_weight_decay: 0.01, batch_size: 16}
    task: {reward: handcrafted, reward_params: {shift: 0.5}}
    budget: 1000
  sparse: {figure: "5.6", algorithm: ddpg, task: {reward: sparse}, budget: 1000}
  discrete: {figure: "DQN", algorithm: dqn, budget: 1000}
  alone: {figure: "5.1", algorithm: ddpg, budget: 1000}
setting:
  pilot: pilot
  reason: the first candidate on which Table 4.1 learns
  experiments: [plain, shifted, sparse, discrete]
"""


def test_the_setting_is_the_base_of_the_experiments_it_lists(tmp_path):
    path = tmp_path / "experiments.yaml"
    path.write_text(SETTING_YAML)
    registry = Registry(path)
    assert registry.setting == ("pilot", "the first candidate on which Table 4.1 learns",
                                ("plain", "shifted", "sparse", "discrete"), None)
    path.write_text(SETTING_YAML.replace("  pilot: pilot\n", "  pilot: pilot\n  budget_trials: 2\n"))
    budgets_from = Registry(path)
    assert budgets_from.setting.budget_trials == 2
    pilot = registry.resolve("pilot", "smoke")
    plain = registry.resolve("plain", "smoke")
    assert plain.task == pilot.task and plain.agent == pilot.agent
    # The experiment's own fields win; reward parameters of the same reward merge.
    shifted = registry.resolve("shifted", "smoke")
    assert shifted.task.reward_params == {"spin_cost": 0.03, "shift": 0.5}
    assert shifted.agent.critic_weight_decay == 0.01 and shifted.agent.batch_size == 16
    # Another reward keeps its own parameters and takes the step and the agent fields.
    sparse = registry.resolve("sparse", "smoke")
    assert sparse.task.reward == "sparse" and sparse.task.reward_params == {}
    assert sparse.task.control_timestep == 0.05 and sparse.task.episode_length == 200
    assert sparse.agent.critic_weight_decay == 0.0
    # Another algorithm takes the task alone; an unlisted experiment is untouched.
    discrete = registry.resolve("discrete", "smoke")
    assert discrete.task == pilot.task and discrete.algorithm == "dqn"
    alone = registry.resolve("alone", "smoke")
    assert alone.task.control_timestep == 0.01 and alone.agent.critic_weight_decay == 0.01
    # It is part of what each listed experiment is: its config hash moves with it.
    without = tmp_path / "without.yaml"
    without.write_text(SETTING_YAML.split("setting:")[0])
    assert Registry(without).resolve("plain", "smoke").config_hash != plain.config_hash
    assert Registry(without).resolve("alone", "smoke").config_hash == alone.config_hash
    assert Registry(without).setting is None
    # A literal profile (the pilot curves') resolves every experiment as declared, so what
    # a pilot measured before the choice does not move with it.
    for name in ("plain", "shifted", "sparse", "discrete", "alone"):
        assert (registry.resolve(name, "measured").config_hash
                == Registry(without).resolve(name, "measured").config_hash), name
    assert registry.resolve("plain", "measured").task.control_timestep == 0.01


def test_an_experiment_that_names_no_reward_takes_the_pilots_with_its_parameters(tmp_path):
    """The pilot's reward is the one an experiment without a reward of its own runs on, so
    the pilot's parameters of it merge with the experiment's (not only when the pilot's
    reward happens to be the default)."""
    path = tmp_path / "experiments.yaml"
    path.write_text(SETTING_YAML.replace(
        "task: {reward: handcrafted, reward_params: {spin_cost: 0.03}, control_timestep: 0.05,",
        "task: {reward: sparse, reward_params: {magnitude: 4.0}, control_timestep: 0.05,").replace(
        "task: {reward: handcrafted, reward_params: {shift: 0.5}}", "task: {reward_params: {shift: -0.5}}"))
    shifted = Registry(path).resolve("shifted", "smoke")
    assert shifted.task.reward == "sparse"
    assert shifted.task.reward_params == {"magnitude": 4.0, "shift": -0.5}


@pytest.mark.parametrize("edit,message", [
    (lambda y: y.replace("  pilot: pilot\n", "  pilot: nope\n"),
     "setting: pilot: unknown experiment 'nope'; allowed: pilot, plain"),
    (lambda y: y.replace("  reason: the first candidate on which Table 4.1 learns\n", "  reason: ''\n"),
     "setting: reason: must be a non-empty string"),
    (lambda y: y.replace("[plain, shifted, sparse, discrete]", "[plain, pilot]"),
     "setting: experiments: 'pilot' is not a declared experiment other than the pilot; "
     "allowed: plain, shifted"),
    (lambda y: y.replace("literal: true", "literal: 1"),
     "profile 'measured': literal: must be true or false, got 1"),
    (lambda y: y.replace("[plain, shifted, sparse, discrete]", "[]"),
     "setting: experiments: must be a non-empty list"),
    (lambda y: y.replace("  reason: the first candidate on which Table 4.1 learns\n", ""),
     r"setting: needs pilot, reason and experiments \(and optionally budget_trials\)"),
    (lambda y: y.replace("  pilot: pilot\n", "  pilot: pilot\n  budget_trials: 0\n"),
     "setting: budget_trials: must be a whole number >= 1, got 0"),
    (lambda y: y.replace("  pilot: pilot\n", "  pilot: pilot\n  budget_trials: two\n"),
     "setting: budget_trials: must be a whole number >= 1, got 'two'"),
])
def test_a_bad_setting_names_its_field(tmp_path, edit, message):
    path = tmp_path / "experiments.yaml"
    path.write_text(edit(SETTING_YAML))
    with pytest.raises(ValueError, match=message):
        Registry(path)


def test_unknown_experiment_or_profile(tiny):
    with pytest.raises(ValueError, match="unknown experiment 'tinny'; allowed: tiny, tiny_dqn"):
        tiny.resolve("tinny", "smoke")
    with pytest.raises(ValueError, match="unknown profile 'fast'; allowed: smoke"):
        tiny.resolve("tiny", "fast")
    with pytest.raises(ValueError, match="unknown experiment"):
        run_or_load("tinny", "smoke", registry=tiny)


def test_run_or_load_refuses_a_run_beyond_the_bound_and_names_the_command(tiny):
    with pytest.raises(ExperimentNotRun, match="python -m ddpg run tiny --profile smoke"):
        run_or_load("tiny", "smoke", registry=tiny, max_seconds=1)
    assert not store.result_folder("smoke", "tiny").exists()


def _run_subprocess(args, env_extra):
    env = {**os.environ, **env_extra}
    return subprocess.Popen([sys.executable, "-m", "ddpg", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _checkpoint_chunks(path: Path) -> int:
    try:
        with np.load(path) as data:
            import json
            return json.loads(str(data["meta"]))["chunks"]
    except Exception:  # not there yet, or being replaced
        return 0


def test_killed_run_is_never_done_and_resumes_bit_identical(tiny, tmp_path, monkeypatch):
    env = {"DDPG_CHECKPOINT_SECONDS": "0"}  # (its compilation cache is its own: see `tiny`)
    proc = _run_subprocess(["run", "tiny", "--profile", "smoke"], env)
    checkpoint = store.work_folder("smoke", "tiny") / "checkpoint.npz"
    # The child compiles its programs cold, which on a loaded machine can take minutes: the
    # wait is long, and running out of it is reported as such, not as a lost checkpoint.
    limit = 600
    deadline = time.time() + limit
    while _checkpoint_chunks(checkpoint) < 3 and proc.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    running = proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert running, proc.stderr.read().decode()[-2000:]
    done_chunks = _checkpoint_chunks(checkpoint)
    assert done_chunks, f"the run checkpointed no chunk within {limit} s"
    assert 3 <= done_chunks < 20
    # Killed: nothing that looks complete, for the store, run_or_load and status alike.
    assert not store.result_folder("smoke", "tiny").exists()
    assert [p.name for p in store.result_folder("smoke", "tiny").parent.iterdir()] == [".work"]
    with pytest.raises(ExperimentNotRun):
        run_or_load("tiny", "smoke", registry=tiny, max_seconds=0)
    row = status.run_status("smoke", "tiny", tiny)
    assert row["state"] == "interrupted" and 0 < row["progress"] < 1

    # status.json is written just after each checkpoint, so a kill can leave it a chunk
    # behind; put it further behind, and the manifest must still say where the run resumed.
    status_path = store.run_folder(tiny.resolve("tiny", "smoke"), (0, 1)) / "status.json"
    store.write_json_atomic(status_path, {**store.read_json(status_path), "steps_done": 0})
    resumed = runner.run_experiment(tiny.resolve("tiny", "smoke"), show_progress=False)
    [group] = resumed.manifest["groups"]
    # It resumed where the checkpoint stood, however far status.json had got.
    every = tiny.resolve("tiny", "smoke").run.eval_every
    assert group["resumed_from_step"] == done_chunks * every and group["trials"] == [0, 1]
    # The manifest says what the run took: time, and this process's peak memory
    # (more than the interpreter with JAX and MuJoCo loaded, less than the machine).
    assert group["wall_time_s"] > 0 and resumed.wall_time_s == group["wall_time_s"]
    assert 0.2 < group["peak_memory_gib"] < 64
    row = status.run_status("smoke", "tiny", tiny)
    assert row["state"] == "done"
    # Its size is that of the files it stores, as status prints it.
    folder = store.result_folder("smoke", "tiny")
    size = row["tally"].bytes_stored
    assert size == sum(p.stat().st_size for p in folder.iterdir() if p.name != "manifest.json")
    assert f"{size / 1e6:.2f} MB" in status.format_table([row])

    monkeypatch.setenv("DDPG_RESULTS", str(tmp_path / "reference"))
    reference = run_or_load("tiny", "smoke", registry=tiny, show_progress=False)
    assert set(reference.metrics) == set(resumed.metrics)
    for name in reference.metrics:
        np.testing.assert_array_equal(resumed.metrics[name], reference.metrics[name], err_msg=name)
    # A trial's final policy reloads with one call and acts as it did in the run.
    policy = load_policy("tiny", "smoke", trial=1, registry=tiny)
    params = np.load(reference.folder / "final_params.npz")
    np.testing.assert_array_equal(policy.state.actor.params["action"]["w"],
                                  params["actor/params/action/w"][1])
    assert policy(np.zeros(4)).shape == (1,)
    returns, trajectory = policy.evaluate(episodes=1)
    assert np.isfinite(returns).all() and trajectory.shape == (50, 3)
    with pytest.raises(ValueError, match="trial: must be one of the stored trials 0-1"):
        load_policy("tiny", "smoke", trial=2, registry=tiny)
    # And once stored, run_or_load loads without running.
    monkeypatch.setattr(runner, "run_experiment", lambda *a, **k: pytest.fail("ran again"))
    again = run_or_load("tiny", "smoke", registry=tiny, max_seconds=0)
    np.testing.assert_array_equal(again.test_returns, reference.test_returns)


def test_submitit_local_jobs_run_show_in_status_and_cancel(tiny):
    pytest.importorskip("submitit")
    [record] = jobs.submit(["tiny_dqn"], "smoke", executor="local", registry=tiny)
    assert record["executor"] == "local"
    seen = set()
    deadline = time.time() + 300
    while time.time() < deadline:
        state = status.run_status("smoke", "tiny_dqn", tiny)["state"]
        seen.add(state)
        if state in ("done", "failed"):
            break
        time.sleep(0.2)
    assert state == "done", (seen, (store.work_folder("smoke", "tiny_dqn") / "submitit").glob("*"))
    assert seen & {"queued", "running"}
    assert store.load(tiny.resolve("tiny_dqn", "smoke")) is not None

    [record] = jobs.submit(["tiny"], "smoke", executor="local", registry=tiny)
    deadline = time.time() + 300
    while status.run_status("smoke", "tiny", tiny)["state"] != "running" and time.time() < deadline:
        time.sleep(0.2)
    assert status.run_status("smoke", "tiny", tiny)["state"] == "running"
    message = jobs.cancel("tiny", "smoke", tiny)
    assert "cancelled tiny" in message
    time.sleep(1.0)
    row = status.run_status("smoke", "tiny", tiny)
    assert row["state"] == "cancelled"
    run_file = store.read_json(store.work_folder("smoke", "tiny") / "status.json")
    # SIGKILL is sent at once, but on a loaded machine the process may take a moment to
    # leave; one that is still alive after the deadline was not killed.
    deadline = time.time() + 30
    while jobs.pid_alive(run_file["pid"]) and time.time() < deadline:
        time.sleep(0.2)
    assert not jobs.pid_alive(run_file["pid"])
    assert not store.result_folder("smoke", "tiny").exists()
    table = status.format_table(status.status_table(registry=tiny))
    assert "tiny_dqn" in table and "done" in table and "cancelled" in table


def test_jobs_of_two_groups_run_side_by_side_and_a_job_of_their_trials_is_refused(tiny):
    pytest.importorskip("submitit")
    first = jobs.submit(["tiny"], "smoke", executor="local", registry=tiny, trials="0")
    second = jobs.submit(["tiny"], "smoke", executor="local", registry=tiny, trials="1")
    assert [r["trials"] for r in first + second] == [[0], [1]]
    with pytest.raises(ValueError, match=r"tiny: trials 0-1 overlap jobs already submitted: ") \
            as refused:
        jobs.submit(["tiny"], "smoke", executor="local", registry=tiny, trials="0-1")
    for record in first + second:
        assert f"trials {record['trials'][0]} " in str(refused.value)
        assert f"(id {record['job_id']})" in str(refused.value)
    deadline = time.time() + 300
    while time.time() < deadline and not all(
            (store.read_json(store.work_folder("smoke", "tiny", (t,)) / "status.json") or {})
            .get("state") == "running" for t in (0, 1)):
        time.sleep(0.2)
    row = status.run_status("smoke", "tiny", tiny)
    assert row["state"] == "running" and row["job"].count("local:") == 2, row
    message = jobs.cancel("tiny", "smoke", tiny)
    assert "trials 0)" in message and "trials 1)" in message
    time.sleep(1.0)
    assert status.run_status("smoke", "tiny", tiny)["state"] == "cancelled"
    for trial in (0, 1):
        run_file = store.read_json(store.work_folder("smoke", "tiny", (trial,)) / "status.json")
        assert run_file["state"] == "cancelled" and not jobs.pid_alive(run_file["pid"])


def test_reward_shift_and_the_reference_are_the_two_offsets_of_section_5_1():
    """The thesis's section 5.1 compares its reward, about -0.5 per step while the pole
    hangs (0.5 cos s1), with the same reward shifted so that the initial policy (which
    barely pushes, so the pole hangs) scores about 0. The reference and `reward_shift` are
    those two, whichever of them the chosen setting's reward starts as."""
    import jax

    from ddpg.training.dm_control_loop import evaluate_dm
    from ddpg.training.train import make_agent

    registry = load_registry()
    shifted, plain = registry.resolve("reward_shift", "full"), registry.resolve("baseline", "full")
    assert shifted.agent == plain.agent
    assert shifted.task.reward == plain.task.reward
    unshifted = {k: v for k, v in shifted.task.reward_params.items() if k != "shift"}
    assert dataclasses.replace(shifted.task, reward_params=unshifted) == plain.task
    agent = make_agent(shifted.agent, shifted.task)
    state = agent.init(jax.random.PRNGKey(0))
    returns = [float(evaluate_dm(agent, state, e.task, 1, seed=0)[0][0]) for e in (shifted, plain)]
    zero, negative = sorted(returns, key=abs)
    steps = plain.task.episode_length
    assert negative < -0.45 * steps, returns
    assert abs(zero) < 0.02 * abs(negative), returns


def test_bridge_ends_are_the_stock_experiment_and_table_4_1():
    registry = load_registry()
    points = registry.bridges["bridge"]
    stock = registry.resolve("bridge_stock", "pilot")
    thesis = registry.resolve("bridge_thesis", "pilot")
    sb3 = registry.resolve("sb3_defaults", "pilot")
    assert stock.agent == sb3.agent and stock.task == sb3.task
    assert stock.run.total_steps == thesis.run.total_steps == 200_000
    # The thesis end is Table 4.1 and the author's defaults in every field but the memory
    # (200k steps fill neither 500k nor 1M), on the stock end's reward.
    assert dataclasses.replace(thesis.agent, replay_capacity=500_000) == DDPGConfig()
    assert thesis.task == dataclasses.replace(stock.task, observation="state")
    changes = {p.change for p in points if p.change and not p.is_pair}
    pairs = [p for p in points if p.is_pair]
    assert len(points) == 2 + 2 * len(changes) + len(pairs)
    assert pairs, "the bridge declares a pair"
    for p in points:
        if p.change is None:
            continue
        e = registry.resolve(p.experiment, "pilot")
        end = stock if p.side == "stock" else thesis
        other = thesis if p.side == "stock" else stock
        differ = {f.name for f in dataclasses.fields(e.agent)
                  if getattr(e.agent, f.name) != getattr(end.agent, f.name)}
        differ |= {f"task.{f.name}" for f in dataclasses.fields(e.task)
                   if getattr(e.task, f.name) != getattr(end.task, f.name)}
        assert differ, p  # a change changes something
        for field in differ:  # ... and takes exactly the other end's value there
            obj, name = (e.task, other.task) if field.startswith("task.") else (e.agent, other.agent)
            key = field.removeprefix("task.")
            assert getattr(obj, key) == getattr(name, key), (p, field)
    # A pair undoes both changes at once: it differs from the thesis end where either
    # reverse point does, and nowhere else.
    reverse = {p.change: registry.resolve(p.experiment, "pilot") for p in points
               if p.side == "thesis" and p.change and not p.is_pair}
    for p in pairs:
        a, b = (reverse[c] for c in p.change.split(" & "))
        both = registry.resolve(p.experiment, "pilot")
        for f in dataclasses.fields(both.agent):
            expected = getattr(a.agent if getattr(a.agent, f.name) != getattr(thesis.agent, f.name)
                               else b.agent, f.name)
            assert getattr(both.agent, f.name) == expected, (p, f.name)
        assert both.task == (a.task if a.task != thesis.task else b.task)


def test_the_code_version_is_part_of_the_hash(monkeypatch):
    from ddpg.experiments import registry

    experiment = load_registry().resolve("baseline", "smoke")
    before = experiment.config_hash
    assert experiment.config_dict()["code_version"] == registry.CODE_VERSION
    monkeypatch.setattr(registry, "CODE_VERSION", registry.CODE_VERSION + 1)
    assert experiment.config_hash != before


def test_status_lists_the_experiments_its_patterns_match(tiny, capsys):
    from ddpg.cli.main import main

    assert main(["status", "tiny_d*", "--profile", "smoke"]) == 0
    lines = capsys.readouterr().out.splitlines()[2:]
    assert [line.split()[1] for line in lines[:-1]] == ["tiny_dqn"]
    # The rows shown, added up per profile.
    assert lines[-1] == ("smoke: 0 of 1 experiments complete, 0 of 2 trials stored, 4,000 "
                         "seed-steps to train")
    assert main(["status", "tiny", "tiny_dqn"]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 2 + 3 * len(tiny.profiles)
    assert main(["status", "bridge_*"]) == 2
    assert "no declared experiment matches bridge_*; declared: tiny, tiny_dqn" in capsys.readouterr().err


def test_run_ends_with_the_status_of_the_experiments_it_ran(tiny, capsys, monkeypatch):
    from ddpg.cli.main import main

    monkeypatch.setattr(jobs, "submit", lambda *args, **kwargs: [])  # nothing trained here
    assert main(["run", "tiny_dqn", "--profile", "smoke"]) == 0
    rows = capsys.readouterr().out.splitlines()[2:]
    assert [line.split()[1] for line in rows] == ["tiny_dqn"]


def test_status_progress_adds_every_unfinished_group_once(tiny):
    experiment = tiny.resolve("tiny", "smoke")  # 2 trials of 2000 steps
    half = experiment.run.total_steps // 2
    for trials, started in (((0,), "2026-01-01T00:00:02"), ((1,), "2026-01-01T00:00:01"),
                            (None, "2026-01-01T00:00:00")):  # an older run of both trials
        folder = store.work_folder("smoke", "tiny", trials)
        store.write_json_atomic(folder / "status.json", {
            "state": "interrupted", "config_hash": experiment.config_hash, "started": started,
            "steps_done": half, "trials": list(trials or experiment.run.seeds)})
    row = status.run_status("smoke", "tiny", tiny)
    # Each group has half of its trial done: half of the experiment; the older run of
    # both trials overlaps them and adds nothing.
    assert row["progress"] == pytest.approx(0.5) and row["state"] == "interrupted", row


def test_the_status_table_widens_to_the_longest_name_and_figure():
    from ddpg.experiments.progress import Progress

    row = {"profile": "pilot", "state": "not run", "progress": 0.0, "wall_time_s": None,
           "device": None}
    rows = [{**row, "experiment": name, "tally": Progress(name, figure, "not run", 0, 4, 1000)}
            for name, figure in (("short", "pilot"),
                                 ("a_name_longer_than_the_thirty_four_columns_of_the_table",
                                  "a figure longer than sixteen"))]
    lines = status.format_table(rows).splitlines()
    # Every column after the names, and after the figures, starts where the header's does.
    starts = {line.index("pilot", len("pilot ")) if "short" in line
              else line.index("a figure") for line in lines[2:]}
    assert starts == {lines[0].index("figure")}
    assert {line.index("not run") for line in lines[2:]} == {lines[0].index("state")}


@pytest.mark.parametrize("name", ["baseline", "dqn"])
def test_a_policy_acts_on_what_its_agent_reads_and_gives_the_same_actions(name):
    import jax

    from ddpg.experiments.loading import Policy
    from ddpg.training.dm_control_loop import greedy_action
    from ddpg.training.train import make_agent

    experiment = load_registry().resolve(name, "smoke")
    agent = make_agent(experiment.agent, experiment.task)
    state = agent.init(jax.random.PRNGKey(3))
    policy = Policy(experiment, 0, agent, state)
    full = greedy_action(agent)
    obs = np.random.default_rng(0).normal(size=(50, experiment.task.observation_size))
    for o in obs.astype(np.float32):
        assert np.array_equal(policy(o), np.asarray(full(state, o)))  # to the bit
    # Only the network that acts is kept: far fewer leaves to pass on each call.
    acting = jax.tree_util.tree_leaves(agent.acting(state))
    assert 0 < len(acting) < len(jax.tree_util.tree_leaves(state)) / 3


def test_keep_only_refuses_a_field_the_state_lacks():
    from ddpg.agents.agent import keep_only
    from ddpg.agents.ddpg import DDPGState

    state = DDPGState(*range(len(DDPGState._fields)))
    assert keep_only(state, "actor") == DDPGState(0, *[None] * (len(DDPGState._fields) - 1))
    with pytest.raises(ValueError, match="fields: must be fields of DDPGState .*got q"):
        keep_only(state, "q")


def test_a_run_of_many_experiments_in_one_process_keeps_its_memory_mappings_bounded(
        tiny_registry):
    """Each experiment's compiled programs hold memory mappings of their machine code
    (about 2,500 for one DDPG run); kept, they fill the kernel's limit on mappings
    (vm.max_map_count, 65,530 by default) some 26 experiments into `run --all` in one
    process, and LLVM aborts. Here 12 experiments run inline in this process: the
    mappings after the last are about those after the second. Kept, the programs of the 10
    between take the count past the bound of 1,000 (checked by keeping them)."""
    text = tiny_yaml(seeds=2, steps=40, eval_every=20, hidden=8, batch_size=4,
                     replay_capacity=100, warmup_steps=10, episode_length=20)
    for i in range(1, 12):  # one shape, many names: each experiment traces and loads anew
        text += (f"  tiny{i}:\n    figure: test\n    algorithm: ddpg\n"
                 "    overrides: {actor_hidden: [8, 8], critic_hidden: [8, 8], batch_size: 4,"
                 " replay_capacity: 100, warmup_steps: 10}\n"
                 "    task: {episode_length: 20}\n    budget: 40\n")
    registry = tiny_registry(text)

    def mappings():
        return len(Path("/proc/self/maps").read_text().splitlines())

    if not Path("/proc/self/maps").exists():
        pytest.skip("needs Linux's /proc/self/maps")
    counts = []
    for name in registry.names:
        jobs.submit([name], "smoke", "inline", None, registry)
        counts.append(mappings())
    assert len(counts) == 12
    assert counts[-1] - counts[1] < 1000, counts


def test_an_experiment_declared_twice_is_refused_naming_it_and_both_lines(tiny_registry):
    twice = TINY_YAML + """  tiny:
    figure: "again"
    algorithm: ddpg
    budget: 2000
"""
    lines = twice.splitlines()
    first, second = (i + 1 for i, line in enumerate(lines) if line == "  tiny:")
    with pytest.raises(ValueError, match=rf"duplicate key 'tiny' on lines {first} and {second}"):
        tiny_registry(twice)
    # A key repeated at any depth is refused the same way; a merge key (<<) is no repeat.
    with pytest.raises(ValueError, match="duplicate key 'budget'"):
        tiny_registry(TINY_YAML.replace("    budget: 2000\n", "    budget: 2000\n    budget: 10\n", 1))
    merged = TINY_YAML.replace("  smoke: {", "  smoke: &smoke {").replace(
        "experiments:\n", "  longer: {<<: *smoke, steps: 4000}\nexperiments:\n")
    assert tiny_registry(merged).profiles["longer"]["steps"] == 4000
