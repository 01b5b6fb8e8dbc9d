"""The dm_control task and its MJX twin: state, starts, episode length, agreement."""
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tasks import cartpole
from tasks.cartpole_dm import episode_record, make_environment
from tasks.cartpole_mjx import CartPoleMJX
from tasks.config import TaskConfig
from tasks.rewards import REWARDS

HORIZON = 100


def test_state_is_the_thesis_state():
    qpos, qvel = np.array([0.3, 3 * math.pi / 2]), np.array([1.0, -2.0])
    s = cartpole.thesis_state(qpos, qvel)
    np.testing.assert_allclose(s, [0.3, -math.pi / 2, 1.0, -2.0])
    assert cartpole.wrap_angle(math.pi) == pytest.approx(-math.pi)  # [-pi, pi)
    assert cartpole.wrap_angle(0.0) == 0.0
    obs = cartpole.dm_control_observation(qpos, qvel)
    np.testing.assert_allclose(obs, [0.3, 0.0, -1.0, 1.0, -2.0], atol=1e-12)


def test_dm_control_observation_matches_dm_controls_own():
    from dm_control import suite

    env = suite.load("cartpole", "swingup", task_kwargs={"random": 3})
    ts = env.reset()
    for _ in range(20):
        ts = env.step(np.array([0.7]))
    ours = cartpole.dm_control_observation(env.physics.data.qpos, env.physics.data.qvel)
    theirs = np.concatenate([ts.observation["position"], ts.observation["velocity"]])
    np.testing.assert_allclose(ours, theirs, atol=1e-12)


@pytest.mark.parametrize("length", [7, 200])
def test_episodes_have_exactly_the_configured_length(length):
    env = make_environment(TaskConfig(episode_length=length), seed=0)
    for _ in range(2):
        ts, steps = env.reset(), 0
        assert ts.first()
        while not ts.last():
            ts = env.step(np.array([0.1]))
            steps += 1
        assert steps == length
        assert ts.discount == 1.0  # a truncation, not a terminal state


def test_an_episode_record_holds_what_the_reward_saw_and_its_return():
    config = TaskConfig(episode_length=50)
    rng = np.random.default_rng(0)
    pushes = iter(rng.uniform(-2, 2, (50, 1)))  # beyond the actuator's range, to be clipped
    states, actions, total = episode_record(config, lambda obs: next(pushes), seed=3)
    assert states.shape == (50, 4) and actions.shape == (50, 1)
    assert np.abs(actions).max() <= 1.0 and np.abs(actions).max() == 1.0
    # The return is the reward of each recorded state and applied action, summed.
    assert total == pytest.approx(float(config.reward_fn()(states, actions).sum()), abs=1e-9)
    again = episode_record(config, lambda obs: np.array([0.0]), seed=3)
    assert abs(abs(again[0][0, 1]) - math.pi) < 0.1  # from the hanging start


def test_swingup_start_hangs_down_and_balance_start_is_near_upright():
    for start, check in [("swingup", lambda s: abs(abs(s[1]) - math.pi) < 0.05),
                         ("balance", lambda s: abs(s[1]) < 0.035 and abs(s[0]) <= 0.1)]:
        env = make_environment(TaskConfig(start=start), seed=1)
        mjx_env = CartPoleMJX(TaskConfig(start=start))
        for i in range(20):
            env.reset()
            assert check(env.task.state(env.physics))
            assert check(np.asarray(mjx_env.state(mjx_env.reset(jax.random.PRNGKey(i)))))


def test_observation_sizes():
    for observation, size in [("state", 4), ("dm_control", 5)]:
        config = TaskConfig(observation=observation)
        assert make_environment(config, seed=0).reset().observation.shape == (size,)
        env = CartPoleMJX(config)
        assert env.observe(env.reset(jax.random.PRNGKey(0))).shape == (size,)


@functools.lru_cache(maxsize=None)
def _mjx_rollout(reward, params, control_timestep=0.01):
    """One compiled MJX rollout per task (compiling MJX takes seconds)."""
    mjx_env = CartPoleMJX(TaskConfig(reward=reward, reward_params=dict(params),
                                     control_timestep=control_timestep))

    @jax.jit
    def roll(state, actions):
        def body(s, a):
            s, _, r, _ = mjx_env.step(s, a)
            return s, (mjx_env.state(s), r)
        return jax.lax.scan(body, state, actions)[1]

    return mjx_env, roll


def _rollout_both(config, qpos, qvel, actions):
    """Step both backends from the same state with the same actions."""
    env = make_environment(config, seed=0)
    env.reset()
    with env.physics.reset_context():
        env.physics.data.qpos[:] = qpos
        env.physics.data.qvel[:] = qvel
    dm_states, dm_rewards = [], []
    for a in actions:
        ts = env.step(a)
        dm_states.append(env.task.state(env.physics))
        dm_rewards.append(ts.reward)

    mjx_env, roll = _mjx_rollout(config.reward, tuple(sorted(config.reward_params.items())),
                                 config.control_timestep)
    mjx_states, mjx_rewards = roll(mjx_env.from_qpos_qvel(qpos, qvel), jnp.asarray(actions))
    return (np.array(dm_states), np.array(dm_rewards),
            np.asarray(mjx_states), np.asarray(mjx_rewards))


@pytest.mark.parametrize("start_qpos,seed", [((0.0, math.pi), 0), ((0.05, 0.02), 1),
                                             ((-1.0, 1.0), 2)])
def test_mjx_twin_follows_dm_control_for_100_steps(start_qpos, seed):
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (HORIZON, 1))
    qvel = rng.normal(0, 0.1, 2)
    dm_s, _, mjx_s, _ = _rollout_both(TaskConfig(), np.array(start_qpos), qvel, actions)
    # Compare angles as angles, so that a wrap at +-pi is no difference.
    diff = dm_s - mjx_s
    diff[:, 1] = (diff[:, 1] + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(diff)) < 1e-4, np.max(np.abs(diff), axis=0)
    assert np.max(np.abs(dm_s[:, 0])) > 0.01  # the cart really moved


def test_control_timestep_holds_the_action_for_whole_physics_steps():
    """At 0.05 s each action is held for five 0.01 s physics steps, on both backends, and
    the twin still follows dm_control (20 control steps: the same 1 s as 100 above)."""
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, (20, 1))
    qpos, qvel = np.array([0.0, math.pi]), rng.normal(0, 0.1, 2)
    coarse = TaskConfig(control_timestep=0.05, reward="swingup")
    assert coarse.physics_steps == 5
    dm_s, dm_r, mjx_s, mjx_r = _rollout_both(coarse, qpos, qvel, actions)
    # dm_control at 0.05 s is dm_control at 0.01 s with every action repeated five times.
    fine_s, fine_r, _, _ = _rollout_both(TaskConfig(reward="swingup"), qpos, qvel,
                                         np.repeat(actions, 5, axis=0))
    np.testing.assert_allclose(dm_s, fine_s[4::5], atol=1e-12)
    np.testing.assert_allclose(dm_r, fine_r[4::5], atol=1e-12)  # one reward per control step
    diff = dm_s - mjx_s
    diff[:, 1] = (diff[:, 1] + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(diff)) < 1e-4, np.max(np.abs(diff), axis=0)
    np.testing.assert_allclose(mjx_r, dm_r, atol=1e-4)
    assert np.max(np.abs(dm_s[:, 0])) > 0.01  # the cart really moved


@pytest.mark.parametrize("control_timestep", [0.0, 0.015, -0.05, True])
def test_control_timestep_must_be_whole_physics_steps(control_timestep):
    with pytest.raises(ValueError, match="control_timestep: must be"):
        TaskConfig(control_timestep=control_timestep)


def test_physics_timestep_is_the_models():
    assert cartpole.load_model().opt.timestep == cartpole.PHYSICS_TIMESTEP


@pytest.mark.parametrize("reward", sorted(REWARDS))
def test_both_backends_give_the_same_reward(reward):
    rng = np.random.default_rng(4)
    # Near upright, so that the sparse rewards are sometimes on.
    actions = rng.uniform(-1, 1, (HORIZON, 1)) * 0.3
    params = {"threshold": 0.05} if reward == "sparse" else {}
    dm_s, dm_r, mjx_s, mjx_r = _rollout_both(
        TaskConfig(reward=reward, reward_params=params), np.array([0.0, 0.01]),
        np.zeros(2), actions)
    np.testing.assert_allclose(mjx_r, dm_r, atol=1e-4)
    # And from one and the same state: the reward is a function of (state, action) only.
    fn = TaskConfig(reward=reward, reward_params=params).reward_fn()
    np.testing.assert_allclose(np.asarray(jax.jit(fn)(jnp.asarray(dm_s, jnp.float32),
                                                     jnp.asarray(actions, jnp.float32))),
                               dm_r, atol=1e-5)


def test_bad_task_config_names_the_field():
    with pytest.raises(ValueError, match="start: unknown 'upright'; allowed: swingup, balance"):
        TaskConfig(start="upright")
    with pytest.raises(ValueError, match="observation: unknown"):
        TaskConfig(observation="pixels")
    with pytest.raises(ValueError, match="episode_length: must be an integer >= 1"):
        TaskConfig(episode_length=0)


def test_early_exit_linesearch_is_bit_identical_to_mjx():
    """The while-loop line search (tasks.mjx_linesearch) against MJX's own scan, over
    hard pushes that pin the cart at the rails and swing the pole, so the slider
    limit keeps the solver busy."""
    from tasks import mjx_linesearch

    assert mjx_linesearch.available()
    rng = np.random.default_rng(7)
    actions = jnp.asarray(np.sign(np.sin(np.arange(600) / 40.0))[:, None]
                          * rng.uniform(0.5, 1.0, (600, 1)), jnp.float32)
    trajectories = []
    for fast in (False, True):
        env = CartPoleMJX(TaskConfig(), fast_linesearch=fast)

        def body(s, a, env=env):
            s, obs, r, _ = env.step(s, a)
            return s, (obs, r)

        trajectories.append(jax.jit(lambda s, a: jax.lax.scan(body, s, a)[1])(
            env.reset(jax.random.PRNGKey(3)), actions))
    (obs_scan, r_scan), (obs_while, r_while) = trajectories
    assert np.max(np.abs(np.asarray(obs_scan)[:, 0])) > 1.5  # the cart reached a rail
    np.testing.assert_array_equal(np.asarray(obs_while), np.asarray(obs_scan))
    np.testing.assert_array_equal(np.asarray(r_while), np.asarray(r_scan))


def test_importing_the_task_and_the_experiments_prints_no_noise():
    """No notice of MJX's optional warp backend, and (with libEGL, no display and MUJOCO_GL
    unset, as on a headless server) no GLFW error about the missing display."""
    import ctypes.util
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    done = subprocess.run([sys.executable, "-c", "import tasks.cartpole_mjx, ddpg.experiments.loading"],
                          capture_output=True, text=True, check=True, env=env)
    assert "Failed to import" not in done.stdout + done.stderr
    if ctypes.util.find_library("EGL"):
        assert "GLFW" not in done.stderr, done.stderr
