"""Prioritized experience replay, the proportional variant (Schaul et al. 2016), as a pytree.

The thesis's future work proposes it for DDPG. Transition i is drawn with probability
P(i) = p_i^alpha / sum_k p_k^alpha, where p_i = |delta_i| + eps is its last TD error;
a new transition gets the largest priority seen so far, so each is replayed at least
once soon. The bias of drawing some transitions more often is undone by the importance
weights w_i = (N P(i))^-beta, divided by the minibatch's largest so that they only ever
scale an update down; beta anneals from its start to 1 over the budget.

The priorities live in a sum tree: a flat array of 2L floats (L the capacity rounded up
to a power of two), node n's children at 2n and 2n + 1, the root at 1, leaf i at L + i
holding p_i^alpha. A draw walks from the root to a leaf in log2(L) gathers, and an
update rewrites each changed leaf's ancestors, one leaf after another, each node the sum
of its two children: a transition drawn twice in one minibatch is written twice, the
later priority kept, and no sum goes stale. Everything is jit- and vmap-friendly and
sits in the agent's state, so a checkpoint holds it and a resumed run continues bit for
bit.

Why our own tree and not flashbax's prioritised buffer: flashbax stores timesteps and
samples consecutive pairs, where this memory stores whole transitions (a time limit's
last step needs its own next state); it would bring flax, orbax and tensorstore with it;
and on this CPU ours is the faster (benchmarks/replay_sampling.py measures both, and
checks that each resumes bit for bit).

The memory itself is `replay.Replay`, unchanged; this module only adds the priorities.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ddpg.agents import replay


class PrioritizedReplay(NamedTuple):
    memory: replay.Replay
    tree: jax.Array          # (2L,) float32: the sum tree of p^alpha; node 0 unused
    max_priority: jax.Array  # the largest p seen so far (before the exponent)


def _leaves(capacity: int) -> int:
    """L: the capacity rounded up to a power of two (at least 1)."""
    return 1 << max(capacity - 1, 0).bit_length()


def depth(memory: PrioritizedReplay) -> int:
    """log2(L): the levels between the root and a leaf."""
    return (memory.tree.shape[0] // 2).bit_length() - 1


def init(capacity: int, example: replay.Transition) -> PrioritizedReplay:
    return PrioritizedReplay(replay.init(capacity, example),
                             jnp.zeros((2 * _leaves(capacity),), jnp.float32),
                             jnp.ones((), jnp.float32))


def total(memory: PrioritizedReplay) -> jax.Array:
    """sum_k p_k^alpha, the root."""
    return memory.tree[1]


def set_leaves(tree: jax.Array, index: jax.Array, value: jax.Array) -> jax.Array:
    """The tree with leaves `index` (int, (n,)) set to `value` ((n,)) and every sum above
    them rewritten from its children, one leaf after another: where an index repeats, the
    later value is kept, and the sums above it are exact either way."""
    leaves = tree.shape[0] // 2

    def one(tree, leaf_value):
        leaf, v = leaf_value
        node = leaf + leaves

        def level_up(_, carry):
            tree, node = carry
            node = node // 2
            return tree.at[node].set(tree[2 * node] + tree[2 * node + 1]), node

        tree = jax.lax.fori_loop(0, leaves.bit_length() - 1, level_up,
                                 (tree.at[node].set(v), node))[0]
        return tree, None

    # Scalar loops, not one vector op per level: XLA then updates the tree in place, where
    # a chain of scatters over the whole minibatch copied the 2L floats at every level (on
    # a CPU, five times slower; benchmarks/replay_sampling.py).
    return jax.lax.scan(one, tree, (index, value))[0]


def add(memory: PrioritizedReplay, transition: replay.Transition, alpha: float) -> PrioritizedReplay:
    """Store one transition (overwriting the oldest when full) at the largest priority so far."""
    position = memory.memory.position
    tree = set_leaves(memory.tree, position[None], (memory.max_priority ** alpha)[None])
    return memory._replace(memory=replay.add(memory.memory, transition), tree=tree)


def find(tree: jax.Array, mass: jax.Array) -> jax.Array:
    """For each `mass` in [0, total), the leaf i whose prefix sum interval holds it: the
    first i with p_0^alpha + ... + p_i^alpha > mass."""
    leaves = tree.shape[0] // 2

    def one(m):
        def level_down(_, carry):
            node, m = carry
            left = tree[2 * node]
            go_right = m >= left
            return 2 * node + go_right.astype(jnp.int32), jnp.where(go_right, m - left, m)

        node, _ = jax.lax.fori_loop(0, leaves.bit_length() - 1, level_down,
                                    (jnp.ones((), jnp.int32), m))
        return node - leaves

    return jax.lax.map(one, mass)


def beta(step: jax.Array, start: float, steps: int) -> jax.Array:
    """The importance weights' exponent: `start` at step 0, rising linearly to 1 at `steps`."""
    progress = jnp.clip(step.astype(jnp.float32) / steps, 0.0, 1.0)
    return start + (1.0 - start) * progress


def sample(memory: PrioritizedReplay, key, batch_size: int, beta_now: jax.Array):
    """A minibatch drawn in proportion to p^alpha: (transitions, their indices, their
    importance weights). Stratified, as in the paper: draw j falls uniformly in the j-th of
    `batch_size` equal slices of the total mass, which spreads a minibatch over the
    memory with the same marginal probabilities as independent draws."""
    mass_total = total(memory)
    offsets = jax.random.uniform(key, (batch_size,), jnp.float32)
    mass = (jnp.arange(batch_size, dtype=jnp.float32) + offsets) * (mass_total / batch_size)
    # Rounding can carry a draw past the last stored leaf onto an empty one.
    index = jnp.minimum(find(memory.tree, mass), jnp.maximum(memory.memory.size - 1, 0))
    return (jax.tree_util.tree_map(lambda buf: buf[index], memory.memory.data), index,
            importance_weights(memory, index, beta_now))


def importance_weights(memory: PrioritizedReplay, index: jax.Array, beta_now) -> jax.Array:
    """(N P(i))^-beta for each drawn i, divided by the largest of the minibatch."""
    leaves = memory.tree.shape[0] // 2
    probability = memory.tree[index + leaves] / total(memory)
    n = memory.memory.size.astype(jnp.float32)
    w = (n * probability) ** -beta_now
    return w / jnp.max(w)


def update_priorities(memory: PrioritizedReplay, index: jax.Array, td_error: jax.Array,
                      alpha: float, eps: float) -> PrioritizedReplay:
    """p_i <- |delta_i| + eps for the transitions just trained on; the running maximum
    follows. Where one index was drawn twice, the later draw's priority is kept."""
    p = jnp.abs(td_error).astype(jnp.float32) + eps
    return memory._replace(tree=set_leaves(memory.tree, index, p ** alpha),
                           max_priority=jnp.maximum(memory.max_priority, jnp.max(p)))
