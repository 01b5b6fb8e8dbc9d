"""Reward functions of the cart-pole, written once for NumPy and JAX.

Every reward takes the thesis's state ``s = (s0, s1, s2, s3)`` (cart position,
pole angle with 0 upright, and their rates) *after* the step, and the action
``a`` that was applied (clipped to [-1, 1]), as dm_control does. Each works on
NumPy arrays (the dm_control host loop) and on JAX arrays or tracers (the MJX
twin): the array module is chosen from the inputs, so both backends run the very
same arithmetic.

Shapes: ``state`` is ``(..., 4)``, ``action`` is ``(..., 1)``; the reward is ``(...)``.
"""
from __future__ import annotations

import functools
import math
from typing import Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np

RewardFn = Callable[[object, object], object]


def _xp(*arrays):
    """The array module of the inputs: jax.numpy for JAX arrays and tracers."""
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def _split(state, action):
    xp = _xp(state, action)
    state = xp.asarray(state)
    action = xp.asarray(action)
    return xp, state[..., 0], state[..., 1], state[..., 3], action[..., 0]


def tolerance(x, xp, bounds=(0.0, 0.0), margin=0.0, sigmoid="gaussian", value_at_margin=0.1):
    """dm_control's ``rewards.tolerance`` for the two sigmoids the cart-pole uses.

    1 inside ``bounds``; outside, a sigmoid of the distance to the bounds in units
    of ``margin`` that equals ``value_at_margin`` one margin away.
    """
    lower, upper = bounds
    in_bounds = (lower <= x) & (x <= upper)
    if margin == 0:
        return xp.where(in_bounds, 1.0, 0.0)
    d = xp.where(x < lower, lower - x, x - upper) / margin
    if sigmoid == "gaussian":
        scale = math.sqrt(-2.0 * math.log(value_at_margin))
        value = xp.exp(-0.5 * (d * scale) ** 2)
    elif sigmoid == "quadratic":
        scale = math.sqrt(1.0 - value_at_margin)
        scaled = d * scale
        value = xp.where(xp.abs(scaled) < 1.0, 1.0 - scaled**2, 0.0)
    else:  # pragma: no cover - only the two sigmoids above are used
        raise ValueError(f"sigmoid: unknown {sigmoid!r}; allowed: gaussian, quadratic")
    return xp.where(in_bounds, 1.0, value)


def handcrafted(state, action, *, cos_weight=0.5, action_cost=0.03, position_cost=0.015,
                spin_cost=0.2, shift=0.0):
    """The thesis's most reliable reward (its section 5):
    r = 0.5 cos(s1) - 0.03 a^2 - 0.015 |s0| - 0.2 s3^2."""
    xp, s0, s1, s3, a = _split(state, action)
    return (cos_weight * xp.cos(s1) - action_cost * a**2 - position_cost * xp.abs(s0)
            - spin_cost * s3**2 + shift)


def handcrafted_terms(state, action, **params) -> dict:
    """`handcrafted`'s terms, each with the sign it is added with: their sum is the
    reward. Splitting a return this way says which part of the reward a policy pays for.
    `params` are `handcrafted`'s, its defaults filling the rest."""
    unknown = set(params) - set(handcrafted.__kwdefaults__)
    if unknown:
        raise ValueError(f"params: unknown {sorted(unknown)} for reward 'handcrafted'; allowed: "
                         f"{', '.join(handcrafted.__kwdefaults__)}")
    p = {**handcrafted.__kwdefaults__, **params}
    xp, s0, s1, s3, a = _split(state, action)
    return {"pole": p["cos_weight"] * xp.cos(s1), "action": -p["action_cost"] * a**2,
            "position": -p["position_cost"] * xp.abs(s0), "spin": -p["spin_cost"] * s3**2,
            "shift": p["shift"] + 0.0 * s0}


def sparse(state, action, *, magnitude=1.0, threshold=0.01, action_cost=0.03, shift=0.0):
    """The thesis's sparse reward (section 5.4): r = k (|s1| < threshold) - 0.03 a^2."""
    xp, _, s1, _, a = _split(state, action)
    upright = xp.where(xp.abs(s1) < threshold, 1.0, 0.0)
    return magnitude * upright - action_cost * a**2 + shift


def swingup(state, action, *, shift=0.0):
    """dm_control's smooth ``cartpole.swingup`` reward, in [0, 1] per step."""
    xp, s0, s1, s3, a = _split(state, action)
    upright = (xp.cos(s1) + 1.0) / 2.0
    centered = (1.0 + tolerance(s0, xp, margin=2.0)) / 2.0
    small_control = (4.0 + tolerance(a, xp, margin=1.0, value_at_margin=0.0,
                                     sigmoid="quadratic")) / 5.0
    small_velocity = (1.0 + tolerance(s3, xp, margin=5.0)) / 2.0
    return upright * small_control * small_velocity * centered + shift


def swingup_sparse(state, action, *, shift=0.0):
    """dm_control's ``cartpole.swingup_sparse``: 1 when centred and upright, else 0."""
    xp, s0, s1, _, a = _split(state, action)
    cart_in_bounds = tolerance(s0, xp, bounds=(-0.25, 0.25))
    angle_in_bounds = tolerance(xp.cos(s1), xp, bounds=(0.995, 1.0))
    return cart_in_bounds * angle_in_bounds + 0.0 * a + shift


REWARDS: Mapping[str, Callable] = {
    "handcrafted": handcrafted,
    "sparse": sparse,
    "swingup": swingup,
    "swingup_sparse": swingup_sparse,
}


def reward_parameters(name: str) -> dict:
    """The parameters of a reward and their defaults."""
    fn = _lookup(name)
    return dict(fn.__kwdefaults__)


def _lookup(name: str):
    if name not in REWARDS:
        raise ValueError(f"reward: unknown name {name!r}; allowed: {', '.join(REWARDS)}")
    return REWARDS[name]


def make_reward(name: str, params: Mapping[str, float] | None = None) -> RewardFn:
    """The reward ``name`` with its parameters bound; validates both.

    >>> float(make_reward("sparse", {"magnitude": 4.0})(np.zeros(4), np.zeros(1)))
    4.0
    """
    fn = _lookup(name)
    params = dict(params or {})
    allowed = reward_parameters(name)
    for key, value in params.items():
        if key not in allowed:
            raise ValueError(f"reward_params: unknown parameter {key!r} for reward {name!r}; "
                             f"allowed: {', '.join(allowed)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"reward_params.{key}: must be a number, got {value!r}")
    if "threshold" in params and params["threshold"] <= 0:
        raise ValueError(f"reward_params.threshold: must be > 0, got {params['threshold']!r}")
    return functools.partial(fn, **{k: float(v) for k, v in params.items()})
