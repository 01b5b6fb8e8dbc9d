"""What JAX is told before it starts, once, when `ddpg` is imported.

- One CPU device per core (or $DDPG_CPU_DEVICES), so that the seeds of a run can use
  every core (`ddpg.training.seed_layout`). An explicit --xla_force_host_platform_device_count in
  XLA_FLAGS wins.
- A persistent compilation cache (or $DDPG_COMPILATION_CACHE; ``off`` disables it),
  since compiling the MJX step dominates short runs: a program compiled once, by a test,
  an experiment or a chapter, loads from disk the next time. $JAX_COMPILATION_CACHE_DIR,
  when set, wins. The cache is bounded (4 GiB), which makes JAX lock it: processes
  running side by side share it safely.

Both must happen before JAX starts its backends; afterwards `configure` changes nothing.
"""
from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import jax

CPU_DEVICES_ENV = "DDPG_CPU_DEVICES"
CACHE_ENV = "DDPG_COMPILATION_CACHE"
CACHE_MAX_BYTES = 4 * 2**30


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    # A bounded cache keeps an access-time file beside each entry, and refuses to write
    # into a folder of entries without them: the folder of the unbounded cache ("xla")
    # is left to older checkouts.
    return Path(base) / "ddpg-thesis" / "xla-bounded"


def cpu_device_count() -> int:
    wanted = os.environ.get(CPU_DEVICES_ENV)
    if not wanted:
        return os.cpu_count() or 1
    try:
        count = int(wanted)
    except ValueError:
        count = 0
    if count < 1:
        raise ValueError(f"{CPU_DEVICES_ENV}: must be an integer >= 1, got {wanted!r}")
    return count


def configure() -> None:
    if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        try:
            jax.config.update("jax_num_cpu_devices", cpu_device_count())
        except RuntimeError:  # the backends have started: keep the devices that exist
            pass
    cache = os.environ.get(CACHE_ENV, str(default_cache_dir()))
    if cache != "off" and not os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        jax.config.update("jax_compilation_cache_dir", cache)
    if importlib.util.find_spec("filelock") is not None:
        # Unbounded, JAX's cache writes entries without a lock: a run that reads an entry
        # another process is still writing (jobs started side by side compile the same
        # programs) can abort inside XLA. With a bound, every read and write holds a
        # file lock, and the oldest entries go first once the bound is reached.
        jax.config.update("jax_compilation_cache_max_size", CACHE_MAX_BYTES)
