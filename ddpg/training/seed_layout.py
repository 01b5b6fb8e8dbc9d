"""The seeds of a run: the keys each trial draws from its seed (`seed_keys`, the same on
both backends), and how the seeds share the machine: devices, and seeds within a device.

On the CPU every core is a JAX device (`ddpg.jax_setup`, applied when `ddpg` is
imported), the seeds are split across the devices with `pmap`, and the seeds of one
device run one after another (`lax.map`) through the very program a lone seed runs.
The batched matrix products of `vmap` round differently for different batch sizes, so
with `vmap` a seed's result would depend on how many seeds share its run; with `map` it
does not: seed 3 trains identically alone, beside nine others, on one core or on two.
On an accelerator the seeds of a device are vmapped, which is what keeps it busy.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import numpy as np

BATCHINGS = ("map", "vmap")


class SeedLayout(NamedTuple):
    """`num_seeds` trials laid out as (devices, per_device); the last slots repeat the
    last seed when the seeds do not divide evenly, and their results are dropped."""
    num_seeds: int
    devices: tuple
    per_device: int
    batching: str

    @property
    def slots(self) -> int:
        return len(self.devices) * self.per_device

    def to_devices(self, tree):
        """(num_seeds, ...) leaves -> (devices, per_device, ...), padded."""
        pad = self.slots - self.num_seeds

        def split(x):
            x = np.asarray(x)
            if pad:
                x = np.concatenate([x, np.repeat(x[-1:], pad, axis=0)])
            return x.reshape((len(self.devices), self.per_device) + x.shape[1:])

        return jax.tree_util.tree_map(split, tree)

    def to_seeds(self, tree):
        """(devices, per_device, ...) leaves -> (num_seeds, ...) host arrays."""
        def join(x):
            x = np.asarray(x)
            return x.reshape((self.slots,) + x.shape[2:])[: self.num_seeds]

        return jax.tree_util.tree_map(join, jax.device_get(tree))

    def seed_shapes(self, tree):
        """The shapes and dtypes `to_seeds` would give, without moving any data."""
        return jax.tree_util.tree_map(
            lambda x: jax.ShapeDtypeStruct((self.num_seeds,) + x.shape[2:], x.dtype), tree)

    def over_seeds(self, fn, in_axes=0):
        """fn of one seed -> fn of this device's seeds (map or vmap over the first axis).
        `in_axes` marks, as for `jax.vmap`, the arguments with a seed axis (0) and those
        shared by every seed (None)."""
        if self.batching == "vmap":
            return jax.vmap(fn, in_axes=in_axes)

        def mapped(*args):
            axes = in_axes if isinstance(in_axes, tuple) else (in_axes,) * len(args)
            # lax.map slices the per-seed arguments; shared ones (None here) pass whole.
            per_seed = [a if ax == 0 else None for a, ax in zip(args, axes)]
            return jax.lax.map(
                lambda xs: fn(*(x if ax == 0 else a for x, a, ax in zip(xs, args, axes))),
                per_seed)

        return mapped


def seed_layout(num_seeds: int, max_devices: int | None = None,
                batching: str | None = None) -> SeedLayout:
    """Spread `num_seeds` over the local devices (at most `max_devices`); batching
    defaults to ``map`` on the CPU and ``vmap`` elsewhere."""
    if num_seeds < 1:
        raise ValueError(f"num_seeds: must be >= 1, got {num_seeds}")
    devices = jax.local_devices()
    if max_devices is not None:
        if max_devices < 1:
            raise ValueError(f"max_devices: must be >= 1, got {max_devices}")
        devices = devices[:max_devices]
    if batching is None:
        batching = "map" if devices[0].platform == "cpu" else "vmap"
    if batching not in BATCHINGS:
        raise ValueError(f"batching: unknown {batching!r}; allowed: {', '.join(BATCHINGS)}")
    used = min(len(devices), num_seeds)
    per_device = math.ceil(num_seeds / used)
    # As few devices as give that many seeds per device: no device only repeats a seed.
    used = math.ceil(num_seeds / per_device)
    return SeedLayout(num_seeds, tuple(devices[:used]), per_device, batching)


def seed_keys(seed: int):
    """The keys of one trial: agent, training environment, evaluation starts."""
    return jax.random.split(jax.random.PRNGKey(seed), 3)
