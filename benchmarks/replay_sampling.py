"""Prioritized replay's own cost per training step: our sum tree (ddpg.agents.prioritized)
beside flashbax's prioritised flat buffer, and beside uniform sampling.

One step is what the agent does around its update: store one transition, draw a
minibatch of 32 by priority, and set the 32 drawn transitions' priorities. The memory
holds Table 4.1's 500,000 transitions, filled by each buffer's own `add` before timing;
the timed steps run in one jitted `lax.scan`, best of `--rounds`. No network is trained:
the figure is the replay's share of a step, to set beside a whole step's cost (about
1 ms per seed on this CPU). Also checks that each buffer's state survives a save and a
reload as arrays, bit for bit, and continues identically (what a resumed run needs).

flashbax is optional (`pip install -e '.[bench]'`); without it only ours is measured.
Records benchmarks/results/replay_sampling_<platform>_<model>.json.

    python benchmarks/replay_sampling.py [--steps 2000] [--rounds 3]
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from ddpg.agents import prioritized, replay
from ddpg.experiments import manifest, throughput
from ddpg.experiments.store import write_json_atomic

CAPACITY, BATCH, OBS, ALPHA = 500_000, 32, 4, 0.6


def _transition(key):
    k1, k2, k3, k4 = jax.random.split(key, 4)
    return replay.Transition(jax.random.normal(k1, (OBS,)), jax.random.uniform(k2, (1,)),
                             jax.random.normal(k3, ()), jax.random.normal(k4, (OBS,)),
                             jnp.zeros((), jnp.bool_))


def ours():
    """(init, step(state, key) -> state, fill(state, n) -> state) of our sum tree."""
    def init():
        return prioritized.init(CAPACITY, _transition(jax.random.PRNGKey(0)))

    def step(memory, key):
        k_add, k_draw, k_p = jax.random.split(key, 3)
        memory = prioritized.add(memory, _transition(k_add), ALPHA)
        _, index, weights = prioritized.sample(memory, k_draw, BATCH, 0.4)
        td = jax.random.normal(k_p, (BATCH,)) * weights
        return prioritized.update_priorities(memory, index, td, ALPHA, 1e-6)

    def fill(memory, key):
        return prioritized.add(memory, _transition(key), ALPHA)

    return init, step, fill


def uniform():
    """The same step with the thesis's uniform memory: store, draw; no priorities."""
    def init():
        return replay.init(CAPACITY, _transition(jax.random.PRNGKey(0)))

    def step(memory, key):
        k_add, k_draw = jax.random.split(key)
        memory = replay.add(memory, _transition(k_add))
        batch = replay.sample(memory, k_draw, BATCH)
        # Keep the draw alive: XLA would drop a sample nobody reads.
        return memory._replace(position=memory.position + 0 * batch.action[0, 0].astype(jnp.int32))

    def fill(memory, key):
        return replay.add(memory, _transition(key))

    return init, step, fill


def flashbax_buffer():
    """flashbax's prioritised flat buffer at the same size, batch and exponent, or None.
    It stores timesteps and samples consecutive pairs (s_t, s_t+1); its CPU path sets
    priorities with a scan over the batch."""
    try:
        import flashbax as fbx
    except ImportError:
        return None
    buffer = fbx.make_prioritised_flat_buffer(max_length=CAPACITY, min_length=BATCH,
                                              sample_batch_size=BATCH, priority_exponent=ALPHA,
                                              device="cpu")
    example = {"obs": jnp.zeros(OBS), "action": jnp.zeros(1), "reward": jnp.zeros(()),
               "done": jnp.zeros((), jnp.bool_)}

    def timestep(key):
        t = _transition(key)
        return {"obs": t.obs, "action": t.action, "reward": t.reward, "done": t.done}

    def init():
        return buffer.init(example)

    def step(state, key):
        k_add, k_draw, k_p = jax.random.split(key, 3)
        state = buffer.add(state, timestep(k_add))
        sample = buffer.sample(state, k_draw)
        n = jnp.float32(CAPACITY)
        weights = (n * sample.probabilities) ** -0.4
        weights = weights / jnp.max(weights)
        td = jax.random.normal(k_p, (BATCH,)) * weights
        return buffer.set_priorities(state, sample.indices, jnp.abs(td) + 1e-6)

    def fill(state, key):
        return buffer.add(state, timestep(key))

    return init, step, fill


def _scan(fn, steps):
    return jax.jit(lambda s, key: jax.lax.scan(lambda c, k: (fn(c, k), None), s,
                                               jax.random.split(key, steps))[0])


def _same(a, b) -> bool:
    return all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in
               zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)))


def measure(name, parts, steps, rounds) -> dict:
    init, step, fill = parts
    state = _scan(fill, CAPACITY)(init(), jax.random.PRNGKey(1))  # full, by its own add
    run = _scan(step, steps)
    jax.block_until_ready(run(state, jax.random.PRNGKey(2)))  # compiles
    seconds = []
    for r in range(rounds):
        start = time.perf_counter()
        jax.block_until_ready(run(state, jax.random.PRNGKey(3 + r)))
        seconds.append(time.perf_counter() - start)
    # A resumed run: the state saved as host arrays, rebuilt, then continued.
    half = run(state, jax.random.PRNGKey(9))
    leaves, treedef = jax.tree_util.tree_flatten(half)
    reloaded = jax.tree_util.tree_unflatten(treedef, [jnp.asarray(np.array(x)) for x in leaves])
    resumes = _same(run(half, jax.random.PRNGKey(10)), run(reloaded, jax.random.PRNGKey(10)))
    us = 1e6 * min(seconds) / steps
    print(f"{name:>20}: {us:7.1f} us per step (store 1, draw {BATCH}, set {BATCH} priorities); "
          f"rounds {1e6 * min(seconds) / steps:.1f}-{1e6 * max(seconds) / steps:.1f}; "
          f"resumes bit for bit: {resumes}")
    return {"us_per_step": us, "rounds_us": [1e6 * s / steps for s in seconds],
            "resumes_bit_identical": resumes}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    if args.steps < 1 or args.rounds < 1:
        parser.error(f"--steps and --rounds: at least 1, got {args.steps} and {args.rounds}")
    started = manifest.now()
    figures = {"uniform": measure("uniform", uniform(), args.steps, args.rounds),
               "ours_sum_tree": measure("ours_sum_tree", ours(), args.steps, args.rounds)}
    fbx = flashbax_buffer()
    if fbx is None:
        print("flashbax: not installed (pip install -e '.[bench]'), skipped")
    else:
        figures["flashbax_prioritised_flat"] = measure("flashbax", fbx, args.steps, args.rounds)
    device = manifest.device_description()
    path = throughput.record_path(device)
    path = path.with_name(path.name.replace("throughput_", "replay_sampling_", 1))
    versions = manifest.package_versions()
    try:
        import flashbax
        versions["flashbax"] = getattr(flashbax, "__version__", "installed")
    except ImportError:
        pass
    write_json_atomic(path, {"figures": figures, "capacity": CAPACITY, "batch": BATCH,
                             "steps": args.steps, "device": device, "packages": versions,
                             "git_commit": manifest.git_commit(), "started": started,
                             "finished": manifest.now(), "command": " ".join(sys.argv)})
    print(json.dumps({"recorded": path.name}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
