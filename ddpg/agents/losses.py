"""The losses of the thesis's algorithms, as small pure functions.

Names follow rlax, which indexes a transition (s_{t-1}, a_{t-1}, r_t, s_t): `q_tm1` is
the value of the transition's first state and action (`Transition`'s s_t, a_t), `r_t` its
reward, `discount_t` gamma (or 0 at an episode's end under time_limit ``terminal``:
`discounts`), `q_t` the target network's value of its next state. We write these few
lines ourselves rather than take rlax's, whose Q-learning loss is a Huber TD error and
not the thesis's mean squared error.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def td_target(r_t, discount_t, q_t):
    """y_j = r_j + gamma Q'(s_{j+1}, .): Algorithm 2 line 9 (Algorithm 1 line 9 with
    q_t = max_a Q'). No gradient flows into the target."""
    return jax.lax.stop_gradient(r_t + discount_t * q_t)


def discounts(discount: float, done_t, time_limit: str):
    """gamma_j of each transition's target: 0 where the episode ended and the time limit
    counts as terminal (y = r, the author's replay memory), else gamma (bootstrap)."""
    if time_limit == "terminal":
        return jnp.where(done_t, 0.0, discount).astype(jnp.float32)
    return jnp.full(jnp.shape(done_t), discount, jnp.float32)


def dqn_target(r_t, discount_t, q_t_all):
    """y_j = r_j + gamma max_a Q(s_{j+1}, a | theta'): Algorithm 1 line 9."""
    return td_target(r_t, discount_t, jnp.max(q_t_all, axis=-1))


def mean_squared_td_error(q_tm1, target, weights=None):
    """C = 1/m sum_j (y_j - Q(s_j, a_j))^2: Algorithm 1 line 10, Algorithm 2 line 10.
    With `weights` (prioritized replay's importance weights), 1/m sum_j w_j (...)^2."""
    if weights is None:
        return jnp.mean((target - q_tm1) ** 2)
    return jnp.mean(weights * (target - q_tm1) ** 2)


def deterministic_policy_loss(q_of_policy, weights=None):
    """C(xi | theta) = -Q(s_j, pi(s_j | xi) | theta), averaged: Algorithm 2 line 11.
    With `weights`, the average weighted as the critic's loss is."""
    if weights is None:
        return -jnp.mean(q_of_policy)
    return -jnp.mean(weights * q_of_policy)


def l2_penalty(params, weight_decay: float):
    """The L2 cost of Table 4.1's weight decay: 0.5 c sum p^2 over every parameter."""
    if weight_decay == 0:
        return jnp.zeros(())
    return 0.5 * weight_decay * sum(jnp.sum(p**2) for p in jax.tree_util.tree_leaves(params))


# Where the policy's tanh stops passing gradient in practice: tanh'(3) = 0.0099, so within
# |z| <= 3 at least 1% of the critic's slope reaches the actor, and tanh(3) = 0.995 leaves
# every action but the last half percent of the range reachable at no cost.
SATURATION_MARGIN = 3.0


def saturation_penalty(z, weight: float, margin: float = SATURATION_MARGIN):
    """c * mean over the batch of sum over action dimensions of max(|z| - m, 0)^2, for the
    policy's final pre-activations z (batch, action_size): zero inside the tanh's working
    range, and outside it a gradient of 2c(|z| - m) sign(z) / batch per sample back
    towards it, where tanh'(z) has all but vanished. Not the thesis: a remedy for actors held at a rail by their own tanh."""
    excess = jnp.maximum(jnp.abs(z) - margin, 0.0)
    return weight * jnp.mean(jnp.sum(excess ** 2, axis=-1))
