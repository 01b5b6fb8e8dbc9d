"""Ornstein-Uhlenbeck exploration noise, in the continuous-time form of the DDPG paper.

dM = -theta M dt + sigma dW, stepped exactly as the Euler-Maruyama update
M <- (1 - theta dt) M + sigma sqrt(dt) N(0, 1). Its stationary variance is
sigma^2 dt / (1 - (1 - theta dt)^2); with the thesis's sigma 0.2 and theta 0.15 and
dt = 0.01 s (the cart-pole's control step) that is 0.1334, the "overall noise
variance 0.13" of its Table 4.1, and the correlation time is 1 / (theta dt), about 670
steps: slow, smooth pushes. Read literally, the thesis's M <- theta M + N(0, sigma)
would have variance 0.041 instead.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def ou_step(noise, key, sigma: float, theta: float, dt: float):
    """One step of the OU process; `noise` has the action's shape."""
    return (1.0 - theta * dt) * noise + sigma * jnp.sqrt(dt) * jax.random.normal(
        key, noise.shape, noise.dtype)


def ou_stationary_variance(sigma: float, theta: float, dt: float) -> float:
    decay = 1.0 - theta * dt
    return sigma**2 * dt / (1.0 - decay**2)
