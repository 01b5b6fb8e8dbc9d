"""A replay memory as a pytree: a ring buffer of transitions, jit- and vmap-friendly.

Each transition records whether it ended its episode, so that an agent can treat the
time limit as terminal (the thesis's author's code) or bootstrap through it.

Without replay (the thesis's Figure 5.5) the memory holds only the last `batch_size`
transitions and `latest` returns exactly those, oldest first.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class Transition(NamedTuple):
    obs: jax.Array       # s_t
    action: jax.Array    # a_t (a vector for DDPG, an index for DQN)
    reward: jax.Array    # r_t
    next_obs: jax.Array  # s_{t+1}
    done: jax.Array      # s_{t+1} ended the episode (its time limit), bool; the agent's
                         # `time_limit` setting decides whether the target bootstraps there


class Replay(NamedTuple):
    data: Transition   # each leaf (capacity, ...)
    position: jax.Array  # where the next transition goes, int32
    size: jax.Array      # transitions stored, int32, at most capacity


def transitions(memory) -> Transition:
    """The stored transitions of a replay memory, uniform (`Replay`) or prioritised (a
    `prioritized.PrioritizedReplay`, which wraps one): each leaf (capacity, ...)."""
    return getattr(memory, "memory", memory).data


def init(capacity: int, example: Transition) -> Replay:
    data = jax.tree_util.tree_map(
        lambda x: jnp.zeros((capacity,) + jnp.shape(x), jnp.asarray(x).dtype), example)
    return Replay(data, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def capacity(replay: Replay) -> int:
    return jax.tree_util.tree_leaves(replay.data)[0].shape[0]


def add(replay: Replay, transition: Transition) -> Replay:
    """Store one transition, overwriting the oldest when full."""
    n = capacity(replay)
    data = jax.tree_util.tree_map(
        lambda buf, x: buf.at[replay.position].set(jnp.asarray(x, buf.dtype)),
        replay.data, transition)
    return Replay(data, (replay.position + 1) % n, jnp.minimum(replay.size + 1, n))


def sample(replay: Replay, key, batch_size: int) -> Transition:
    """A uniform random minibatch (with replacement) of the stored transitions."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(replay.size, 1))
    return jax.tree_util.tree_map(lambda buf: buf[idx], replay.data)


def latest(replay: Replay, batch_size: int) -> Transition:
    """The last `batch_size` stored transitions, oldest first."""
    idx = (replay.position - batch_size + jnp.arange(batch_size)) % capacity(replay)
    return jax.tree_util.tree_map(lambda buf: buf[idx], replay.data)


def minibatch(replay: Replay, key, batch_size: int, use_replay: bool = True) -> Transition:
    """What an update trains on, for either agent: a uniform sample of the memory, or
    (without replay) its last `batch_size` transitions in order."""
    return sample(replay, key, batch_size) if use_replay else latest(replay, batch_size)
