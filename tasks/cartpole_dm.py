"""The cart-pole on dm_control: the reference environment, stepped by MuJoCo C.

`make_environment(task_config, seed)` returns a `dm_env.Environment` whose
observation is a flat float array (the thesis's state or dm_control's 5-d one),
whose reward is the configured one, and whose episodes last exactly
``episode_length`` steps (the last step is a truncation: discount stays 1).
"""
from __future__ import annotations

import dm_env
import numpy as np
from dm_control.rl import control
from dm_control.suite import base
from dm_control.suite import cartpole as dm_cartpole
from dm_env import specs

from tasks import cartpole
from tasks.config import TaskConfig


class ThesisCartPole(base.Task):
    """dm_control Task with the thesis's state, rewards and starts."""

    def __init__(self, config: TaskConfig, random=None):
        self.config = config
        self._reward = config.reward_fn()
        super().__init__(random=random)

    def initialize_episode(self, physics):
        qpos, qvel = cartpole.sample_start_numpy(self.config.start, self.random)
        physics.data.qpos[:] = qpos
        physics.data.qvel[:] = qvel
        super().initialize_episode(physics)

    def before_step(self, action, physics):
        # Clip here so that the reward sees the action the actuator applied.
        physics.set_control(np.clip(action, -1.0, 1.0))

    def state(self, physics) -> np.ndarray:
        return cartpole.thesis_state(physics.data.qpos.copy(), physics.data.qvel.copy())

    def get_observation(self, physics):
        obs = cartpole.observe(self.config.observation, physics.data.qpos.copy(),
                               physics.data.qvel.copy())
        return {"observation": obs.astype(np.float32)}

    def get_reward(self, physics):
        return float(self._reward(self.state(physics), physics.data.ctrl.copy()))


class ConstantLengthEnvironment(dm_env.Environment):
    """Ends every episode after exactly ``episode_length`` steps, by counting them
    (dm_control's time limit divides floats and can be off by one step)."""

    def __init__(self, env: control.Environment, episode_length: int):
        self._env = env
        self._episode_length = episode_length
        self._t = 0

    @property
    def physics(self):
        return self._env.physics

    @property
    def task(self):
        return self._env.task

    def reset(self) -> dm_env.TimeStep:
        self._t = 0
        ts = self._env.reset()
        return ts._replace(observation=ts.observation["observation"])

    def step(self, action) -> dm_env.TimeStep:
        ts = self._env.step(np.asarray(action, dtype=np.float64))
        self._t += 1
        obs = ts.observation["observation"]
        if self._t >= self._episode_length:
            return dm_env.truncation(ts.reward, obs)
        return dm_env.transition(ts.reward, obs)

    def observation_spec(self):
        return specs.Array((self._env.task.config.observation_size,), np.float32,
                           name="observation")

    def action_spec(self):
        return self._env.action_spec()


def make_environment(config: TaskConfig | None = None, seed: int | None = None):
    """The thesis's cart-pole as a dm_env environment on dm_control's physics."""
    config = config or TaskConfig()
    physics = dm_cartpole.Physics.from_xml_string(*dm_cartpole.get_model_and_assets())
    task = ThesisCartPole(config, random=seed)
    # n_sub_steps: dm_control holds the action for that many physics steps per control step.
    env = control.Environment(physics, task, time_limit=float("inf"),
                              n_sub_steps=config.physics_steps)
    return ConstantLengthEnvironment(env, config.episode_length)


def episode_observations(config: TaskConfig, act, seed: int) -> np.ndarray:
    """The observations of one episode of the task under `act` (observation -> action),
    from `seed`'s start: (steps, observation size), float32."""
    env = make_environment(config, seed=seed)
    timestep, seen = env.reset(), []
    while not timestep.last():
        seen.append(np.asarray(timestep.observation, np.float32))
        timestep = env.step(act(timestep.observation))
    return np.stack(seen)


def episode_record(config: TaskConfig, act, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    """One episode of the task under `act` (observation -> action) from `seed`'s start:
    the thesis's state after each step (steps, 4), the action the actuator applied (clipped
    to [-1, 1], what the reward sees; (steps, 1)) and the return."""
    env = make_environment(config, seed=seed)
    timestep, states, actions, total = env.reset(), [], [], 0.0
    while not timestep.last():
        timestep = env.step(act(timestep.observation))
        states.append(env.task.state(env.physics))
        actions.append(env.physics.data.ctrl.copy())
        total += timestep.reward
    return np.stack(states), np.stack(actions), float(total)
