"""The two training loops: warm-up without updates, then one update per step; both
backends give results of the same layout; the fast path is deterministic."""
import dataclasses

import jax
import numpy as np
import pytest

from ddpg import jax_setup
from ddpg.agents.config import DDPGConfig, DQNConfig
from ddpg.agents.ddpg import make_ddpg
from ddpg.agents.dqn import make_dqn
from ddpg.training.dm_control_loop import train_dm_control
from ddpg.training.mjx_loop import make_functions, train_mjx
from ddpg.training.run_config import RunConfig
from ddpg.training.seed_layout import seed_keys, seed_layout
from tasks.cartpole_mjx import CartPoleMJX
from tasks.config import TaskConfig

TASK = TaskConfig(episode_length=10)
TINY = dict(actor_hidden=(16, 16), critic_hidden=(16, 16), batch_size=8, replay_capacity=100,
            warmup_steps=20)


def _adam_count(opt_state):
    return int(np.asarray(opt_state[0].count).ravel()[0])


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]


def test_fast_path_warmup_does_not_update_then_updates_every_step():
    agent = make_ddpg(DDPGConfig(**TINY), TASK.observation_size)
    run = RunConfig(total_steps=30, seeds=(0, 1), eval_every=10, eval_episodes=1)
    layout = seed_layout(len(run.seeds), max_devices=1)
    init, chunk, _ = make_functions(agent, CartPoleMJX(TASK), run, layout)
    keys = layout.to_devices(np.stack([np.asarray(seed_keys(s)) for s in run.seeds]))
    carry = init(keys[:, :, 0], keys[:, :, 1])
    initial = layout.to_seeds(carry.agent)
    for t0 in (0, 10):
        carry, (_, metrics) = chunk(carry, np.int32(t0))
        assert np.isnan(np.asarray(metrics["critic_loss"])).all()
    warm = layout.to_seeds(carry.agent)
    for a, b in zip(_leaves(initial.actor) + _leaves(initial.critic) + _leaves(initial.critic_target),
                    _leaves(warm.actor) + _leaves(warm.critic) + _leaves(warm.critic_target)):
        np.testing.assert_array_equal(a, b)
    assert np.asarray(warm.step).tolist() == [20, 20] and int(warm.replay.size[0]) == 20
    carry, (_, metrics) = chunk(carry, np.int32(20))
    trained = layout.to_seeds(carry.agent)
    # Transitions 21..30 each trigger exactly one update.
    assert _adam_count(trained.critic_opt) == 10 and _adam_count(trained.actor_opt) == 10
    assert np.isfinite(np.asarray(metrics["critic_loss"])).all()
    assert any(not np.array_equal(a, b) for a, b in zip(_leaves(warm.actor), _leaves(trained.actor)))


@pytest.mark.parametrize("sampling", ["uniform", "prioritized"])
def test_a_chunk_that_learns_throughout_runs_without_the_branch_and_gives_the_same_numbers(sampling):
    """Once a chunk's first step learns, `chunk` runs the program compiled without the
    learning branch (faster: no copy of the agent per step); the branching program, run on
    the same carry, must agree with it to the bit."""
    agent = make_ddpg(DDPGConfig(**TINY, replay_sampling=sampling), TASK.observation_size)
    run = RunConfig(total_steps=30, seeds=(0, 1), eval_every=10, eval_episodes=1)
    layout = seed_layout(len(run.seeds), max_devices=1)
    init, chunk, _ = make_functions(agent, CartPoleMJX(TASK), run, layout)
    keys = layout.to_devices(np.stack([np.asarray(seed_keys(s)) for s in run.seeds]))
    ends = []
    for program in (chunk.learning, chunk.warming):
        carry = init(keys[:, :, 0], keys[:, :, 1])
        for t0 in (0, 10):
            carry, _ = chunk(carry, np.int32(t0))
        carry, (returns, metrics) = program(carry, np.int32(20))
        ends.append(_leaves(layout.to_seeds(carry)) + _leaves((returns, metrics)))
    assert _adam_count(layout.to_seeds(carry.agent).critic_opt) == 10
    assert len(ends[0]) == len(ends[1])
    for a, b in zip(*ends):
        np.testing.assert_array_equal(a, b)


def test_host_loop_warmup_and_layout():
    agent = make_ddpg(DDPGConfig(**TINY), TASK.observation_size)
    run = RunConfig(total_steps=30, seeds=(0,), eval_every=10, eval_episodes=2, backend="dm_control")
    result = train_dm_control(agent, TASK, run)
    assert _adam_count(result.final_state.critic_opt) == 10
    assert result.test_returns.shape == (1, 4, 2)
    assert result.test_trajectories.shape == (1, 4, 10, 3)
    assert result.train_returns.shape == (1, 3)
    assert np.isnan(result.train_metrics["critic_loss"][0, :2]).all()
    assert np.isfinite(result.train_metrics["critic_loss"][0, 2])


def test_fast_path_layout_determinism_and_dqn():
    run = RunConfig(total_steps=40, seeds=(0, 3), eval_every=20, eval_episodes=2)
    env = CartPoleMJX(TaskConfig(episode_length=10))
    agent = make_dqn(DQNConfig(hidden=(16,), batch_size=8, replay_capacity=100, warmup_steps=10),
                     env.observation_size)
    first = train_mjx(agent, env, run)
    second = train_mjx(agent, env, run)
    assert first.test_returns.shape == (2, 3, 2)
    assert first.test_trajectories.shape == (2, 3, 10, 3)
    assert first.train_returns.shape == (2, 4)
    for name, value in first.arrays().items():
        np.testing.assert_array_equal(value, second.arrays()[name], err_msg=name)
    # Different seeds are different trials.
    assert not np.array_equal(first.train_returns[0], first.train_returns[1])
    # Trajectories hold actions in [-1, 1] and the normalised angle in [-1, 1).
    traj = first.test_trajectories
    assert np.all(np.abs(traj[..., 0]) <= 1) and np.all(np.abs(traj[..., 2]) <= 1)


def test_a_seed_trains_the_same_alone_beside_others_and_on_any_number_of_cores():
    """The CPU layout (seeds over devices, `lax.map` within one) makes a seed's run
    independent of its company: bit-identical metrics alone and as the second of three
    seeds spread over two devices (one device where only one exists). The old layout (all
    seeds vmapped on one device) rounds its batched products differently: it agrees to a
    float tolerance over this short run (chaos amplifies the difference over long ones)."""
    env = CartPoleMJX(TaskConfig(episode_length=50))
    agent = make_ddpg(DDPGConfig(**{**TINY, "warmup_steps": 40}), env.observation_size)
    three = RunConfig(total_steps=200, seeds=(0, 1, 2), eval_every=100, eval_episodes=1)
    alone = train_mjx(agent, env, dataclasses.replace(three, seeds=(1,)), layout=seed_layout(1))
    spread = seed_layout(3, max_devices=2)
    assert (len(spread.devices), spread.per_device) == (min(2, jax.local_device_count()),
                                                       2 if jax.local_device_count() >= 2 else 3)
    company = train_mjx(agent, env, three, layout=spread)
    assert np.isfinite(company.train_metrics["critic_loss"][:, -1]).all()
    for name, value in company.arrays().items():
        if name != "eval_steps":
            np.testing.assert_array_equal(value[1:2], alone.arrays()[name], err_msg=name)
    assert not np.array_equal(company.test_returns[0], company.test_returns[1])
    vmapped = train_mjx(agent, env, three, layout=seed_layout(3, max_devices=1, batching="vmap"))
    for name in ("test_returns", "train_returns"):
        np.testing.assert_allclose(vmapped.arrays()[name], company.arrays()[name],
                                   rtol=1e-4, err_msg=name)


def test_seed_layout_pads_and_unpads_and_rejects_bad_input():
    layout = seed_layout(3, max_devices=2)
    tree = {"x": np.arange(3 * 2).reshape(3, 2)}
    on_devices = layout.to_devices(tree)
    assert on_devices["x"].shape == (len(layout.devices), layout.per_device, 2)
    np.testing.assert_array_equal(layout.to_seeds(on_devices)["x"], tree["x"])
    for kwargs, field in [({"num_seeds": 0}, "num_seeds"), ({"num_seeds": 2, "max_devices": 0},
                          "max_devices"), ({"num_seeds": 2, "batching": "pmap"}, "batching")]:
        with pytest.raises(ValueError, match=field):
            seed_layout(**kwargs)


def test_cpu_device_count_names_the_variable(monkeypatch):
    monkeypatch.setenv(jax_setup.CPU_DEVICES_ENV, "two")
    with pytest.raises(ValueError, match=jax_setup.CPU_DEVICES_ENV):
        jax_setup.cpu_device_count()
    monkeypatch.setenv(jax_setup.CPU_DEVICES_ENV, "3")
    assert jax_setup.cpu_device_count() == 3


def test_the_compilation_cache_is_bounded_so_that_jax_locks_it():
    """Processes side by side (local jobs, a test beside a run) share the persistent
    cache; JAX holds a file lock around each read and write only when it is bounded."""
    import jax

    assert jax.config.jax_compilation_cache_max_size == jax_setup.CACHE_MAX_BYTES
