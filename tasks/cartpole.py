"""What both backends share: the MuJoCo model, the start states, the observations.

The model is dm_control's suite ``cartpole.xml`` (10 ms timestep, RK4, cart on a
+-1.8 m rail, pole 1 m, action in [-1, 1] with gear 10). Functions here take
``qpos = (slider, hinge)`` and ``qvel`` and work on NumPy or JAX arrays alike.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from dm_control.suite import cartpole as dm_cartpole

PHYSICS_TIMESTEP = 0.01  # seconds: cartpole.xml's <option timestep>, checked by a test

# dm_control's start distributions (suite/cartpole.py, Balance.initialize_episode).
SWINGUP_POSITION_STD = 0.01   # slider and hinge (around pi) noise
BALANCE_SLIDER_RANGE = 0.1    # slider ~ U(-0.1, 0.1)
BALANCE_HINGE_RANGE = 0.034   # hinge ~ U(-0.034, 0.034)
VELOCITY_STD = 0.01


def _xp(*arrays):
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def load_model() -> mujoco.MjModel:
    """dm_control's cart-pole model, as a MuJoCo C model."""
    xml, assets = dm_cartpole.get_model_and_assets()
    return mujoco.MjModel.from_xml_string(xml, assets)


def physics_steps_per_control(control_timestep) -> int:
    """Physics steps per control step; the control step must be a whole number of them."""
    if isinstance(control_timestep, bool) or not isinstance(control_timestep, (int, float)):
        raise ValueError(f"control_timestep: must be a number of seconds, got {control_timestep!r}")
    steps = round(control_timestep / PHYSICS_TIMESTEP)
    if steps < 1 or abs(steps * PHYSICS_TIMESTEP - control_timestep) > 1e-9:
        raise ValueError(f"control_timestep: must be a positive multiple of the physics step "
                         f"{PHYSICS_TIMESTEP} s (0.01, 0.02, 0.05, ...), got {control_timestep!r}")
    return steps


def wrap_angle(angle):
    """Wrap to [-pi, pi); 0 is upright in dm_control's hinge convention."""
    xp = _xp(angle)
    return xp.mod(angle + math.pi, 2.0 * math.pi) - math.pi


def thesis_state(qpos, qvel):
    """The thesis's state (its Figure 4.3): s0, s1 = wrapped pole angle, s2, s3."""
    xp = _xp(qpos, qvel)
    return xp.stack([qpos[..., 0], wrap_angle(qpos[..., 1]), qvel[..., 0], qvel[..., 1]], axis=-1)


def dm_control_observation(qpos, qvel):
    """dm_control's cart-pole observation: cart position, cos, sin, cart and pole rates."""
    xp = _xp(qpos, qvel)
    return xp.stack([qpos[..., 0], xp.cos(qpos[..., 1]), xp.sin(qpos[..., 1]),
                     qvel[..., 0], qvel[..., 1]], axis=-1)


def observe(observation: str, qpos, qvel):
    if observation == "state":
        return thesis_state(qpos, qvel)
    return dm_control_observation(qpos, qvel)


def sample_start_numpy(start: str, random: np.random.RandomState):
    """A start (qpos, qvel) drawn as dm_control draws it, from a NumPy RandomState."""
    if start == "swingup":
        qpos = np.array([SWINGUP_POSITION_STD * random.randn(),
                         math.pi + SWINGUP_POSITION_STD * random.randn()])
    else:
        qpos = np.array([random.uniform(-BALANCE_SLIDER_RANGE, BALANCE_SLIDER_RANGE),
                         random.uniform(-BALANCE_HINGE_RANGE, BALANCE_HINGE_RANGE)])
    qvel = VELOCITY_STD * random.randn(2)
    return qpos, qvel


def sample_start_jax(start: str, key):
    """The same distribution as `sample_start_numpy`, drawn with a JAX key (float32)."""
    k_pos, k_vel = jax.random.split(key)
    if start == "swingup":
        qpos = jnp.array([0.0, math.pi]) + SWINGUP_POSITION_STD * jax.random.normal(k_pos, (2,))
    else:
        limits = jnp.array([BALANCE_SLIDER_RANGE, BALANCE_HINGE_RANGE])
        qpos = jax.random.uniform(k_pos, (2,), minval=-limits, maxval=limits)
    qvel = VELOCITY_STD * jax.random.normal(k_vel, (2,))
    return qpos.astype(jnp.float32), qvel.astype(jnp.float32)
