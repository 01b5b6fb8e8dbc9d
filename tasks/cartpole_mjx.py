"""The MJX twin of the cart-pole: the same MuJoCo model, stepped in JAX.

Pure functions over an `EnvState` pytree, jittable and vmappable, so that a whole
training run can be one compiled program. Observations, rewards and start
distributions are the very functions the dm_control environment uses.

MJX refuses the energy flag that cartpole.xml enables; the dynamics do not use it,
so it is switched off (``opt.enableflags = 0``). On the CPU the constraint solver's
line search stops when it has converged (`tasks.mjx_linesearch`): bit-identical, cheaper.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from tasks.mjx_import import mjx

from tasks import cartpole
from tasks.config import TaskConfig
from tasks.mjx_linesearch import mjx_step


class EnvState(NamedTuple):
    data: mjx.Data
    t: jax.Array  # steps taken in this episode, int32


class CartPoleMJX:
    """reset / step / observe / state of the thesis's cart-pole, in JAX."""

    def __init__(self, config: TaskConfig | None = None, fast_linesearch: bool | None = None):
        self.config = config or TaskConfig()
        # Measured on the CPU only; on an accelerator a loop with a data-dependent end
        # may cost more than it saves, so there MJX's own loop stays until measured.
        self._fast_linesearch = (jax.default_backend() == "cpu" if fast_linesearch is None
                                 else fast_linesearch)
        model = cartpole.load_model()
        model.opt.enableflags = 0
        self._model = mjx.put_model(model)
        self._template = mjx.make_data(self._model)
        self._reward = self.config.reward_fn()
        self.observation_size = self.config.observation_size
        self.action_size = 1
        self.episode_length = self.config.episode_length
        self.physics_steps = self.config.physics_steps

    def from_qpos_qvel(self, qpos, qvel) -> EnvState:
        data = self._template.replace(qpos=jnp.asarray(qpos, jnp.float32),
                                      qvel=jnp.asarray(qvel, jnp.float32))
        return EnvState(data, jnp.zeros((), jnp.int32))

    def reset(self, key) -> EnvState:
        return self.from_qpos_qvel(*cartpole.sample_start_jax(self.config.start, key))

    def observe(self, state: EnvState) -> jax.Array:
        return cartpole.observe(self.config.observation, state.data.qpos, state.data.qvel)

    def state(self, state: EnvState) -> jax.Array:
        """The thesis's 4-d state, whatever the observation."""
        return cartpole.thesis_state(state.data.qpos, state.data.qvel)

    def step(self, state: EnvState, action):
        """One control step: the action held for `physics_steps` steps of the model.
        Returns (state, observation, reward, done); `done` marks the last step of a
        constant-length episode (the time limit; what it means to a learner is the
        agent's choice)."""
        action = jnp.clip(jnp.asarray(action, jnp.float32).reshape(1), -1.0, 1.0)
        data = state.data.replace(ctrl=action)
        if self.physics_steps == 1:
            data = mjx_step(self._model, data, self._fast_linesearch)
        else:  # a loop, not an unrolled copy per physics step: one body to compile
            data = jax.lax.fori_loop(
                0, self.physics_steps,
                lambda _, d: mjx_step(self._model, d, self._fast_linesearch), data)
        next_state = EnvState(data, state.t + 1)
        reward = self._reward(self.state(next_state), action).astype(jnp.float32)
        done = next_state.t >= self.episode_length
        return next_state, self.observe(next_state), reward, done
