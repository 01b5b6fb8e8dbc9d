"""Checkpoints of a run in progress: the whole training carry and history, saved
atomically at chunk boundaries, so that a killed run resumes bit-identically."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import jax
import numpy as np

from ddpg.training.outputs import write_file_atomic
from ddpg.training.result import History

CHECKPOINT_INTERVAL_S = float(os.environ.get("DDPG_CHECKPOINT_SECONDS", "60"))


class Checkpointer:
    """Saves the training carry and history at chunk boundaries, at most every
    `interval_s` seconds (and always at the last chunk), atomically."""

    def __init__(self, folder: Path, config_hash: str, total_chunks: int,
                 interval_s: float = CHECKPOINT_INTERVAL_S, on_save=None):
        self.path = Path(folder) / "checkpoint.npz"
        self.config_hash = config_hash
        self.total_chunks = total_chunks
        self.interval_s = interval_s
        self.on_save = on_save
        self._last = time.monotonic()
        # The chunks a run resumed from, as the checkpoint itself says (0: it started
        # fresh). status.json is written after each checkpoint, so a kill between the two
        # leaves it a chunk behind: the checkpoint is what the run actually continued.
        self.resumed_chunks = 0

    def load(self, template_carry):
        """(chunks done, carry, history) from the checkpoint of this config, or None.
        `template_carry` gives the structure and dtypes (arrays or jax.ShapeDtypeStruct)."""
        if not self.path.exists():
            return None
        with np.load(self.path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            if meta["config_hash"] != self.config_hash:
                return None
            leaves, treedef = jax.tree_util.tree_flatten(template_carry)
            if meta["num_leaves"] != len(leaves):
                return None
            restored = [np.asarray(data[f"carry_{i}"]) for i in range(len(leaves))]
            n_eval, n_chunks = meta["num_evaluations"], meta["chunks"]
            history = History(
                [data[f"test_returns_{i}"] for i in range(n_eval)],
                [data[f"test_trajectories_{i}"] for i in range(n_eval)],
                [data[f"train_returns_{i}"] for i in range(n_chunks)],
                [{k: data[f"metric_{k}_{i}"] for k in meta["metric_names"]} for i in range(n_chunks)])
        carry = jax.tree_util.tree_unflatten(
            treedef, [jax.numpy.asarray(x, dtype=t.dtype) for x, t in zip(restored, leaves)])
        self.resumed_chunks = n_chunks
        return n_chunks, carry, history

    def due(self, chunks_done: int) -> bool:
        """Whether a save is due after `chunks_done` chunks: the interval has passed, or
        this is the last chunk. Asked first, so that no carry leaves the devices for
        nothing."""
        last = chunks_done == self.total_chunks
        return last or time.monotonic() - self._last >= self.interval_s

    def save(self, chunks_done: int, carry, history) -> None:
        arrays = {f"carry_{i}": np.asarray(x)
                  for i, x in enumerate(jax.tree_util.tree_leaves(jax.device_get(carry)))}
        metric_names = sorted(history.metrics[0]) if history.metrics else []
        for i, x in enumerate(history.test_returns):
            arrays[f"test_returns_{i}"] = x
        for i, x in enumerate(history.test_trajectories):
            arrays[f"test_trajectories_{i}"] = x
        for i, x in enumerate(history.train_returns):
            arrays[f"train_returns_{i}"] = x
        for i, m in enumerate(history.metrics):
            for k in metric_names:
                arrays[f"metric_{k}_{i}"] = m[k]
        meta = {"config_hash": self.config_hash, "chunks": chunks_done,
                "num_evaluations": len(history.test_returns), "metric_names": metric_names,
                "num_leaves": len(jax.tree_util.tree_leaves(carry))}
        arrays["meta"] = np.array(json.dumps(meta))
        # A failed save (a full disk) leaves the last good checkpoint as it was.
        write_file_atomic(self.path, lambda f: np.savez(f, **arrays), binary=True,
                          prefix="checkpoint.tmp-", suffix=".npz")
        self._last = time.monotonic()
        if self.on_save is not None:
            self.on_save(chunks_done)
