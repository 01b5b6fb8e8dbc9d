"""Ornstein-Uhlenbeck exploration noise: dM = -theta M dt + sigma dW, one step per action.

Stepped as the Euler-Maruyama update M <- (1 - theta dt) M + sigma sqrt(dt) N(0, 1), with
dt in units of one control step. Its stationary variance is
sigma^2 dt / (1 - (1 - theta dt)^2) and its lag-one autocorrelation 1 - theta dt.

- dt = 1 is the thesis's author's code (ddpg.py at commit 8071dcf, line 54:
  M <- M - theta M + N(0, sigma)): with sigma 0.2 and theta 0.15, variance 0.144 and
  lag-one correlation 0.85, about 6 steps of memory. This is the default.
- dt = 0.01 is the reading of stable-baselines3 and OpenAI baselines: variance 0.1334
  and about 1 / (theta dt) = 670 steps of memory (slow, smooth pushes).

The thesis's "overall noise variance 0.13" is the continuous-time sigma^2 / (2 theta);
its text M <- theta M + N(0, sigma), read literally, would have variance 0.041.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp


def ou_step(noise, key, sigma: float, theta: float, dt: float):
    """One step of the OU process; `noise` has the action's shape."""
    return (1.0 - theta * dt) * noise + sigma * jnp.sqrt(dt) * jax.random.normal(
        key, noise.shape, noise.dtype)


def ou_stationary_variance(sigma: float, theta: float, dt: float) -> float:
    decay = 1.0 - theta * dt
    return sigma**2 * dt / (1.0 - decay**2)


def ou_memory_steps(theta: float, dt: float) -> float:
    """How many steps the process takes to forget itself: its autocorrelation at lag n is
    (1 - theta dt)^n, which falls to 1/e at n = -1 / log(1 - theta dt)."""
    return -1.0 / math.log1p(-theta * dt)
