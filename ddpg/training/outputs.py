"""Writing a run's results to a folder, atomically.

Everything is written into a temporary sibling folder, which is renamed into place
only when complete; a killed run leaves at most a ``.tmp-*`` folder, never a folder
that looks finished. A complete folder holds ``config.json``, ``metrics.npz``,
``final_params.npz`` (the acting network of every trial, compressed) and ``manifest.json``
with ``"status": "complete"`` and the size and SHA-256 of every other file.

A single file is written the same way (`write_file_atomic`): into a temporary sibling,
then renamed over the old one. Where the disk is full, the temporary file or folder is
removed, what was there before (the last good checkpoint, say) is kept, and the error
names the folder (`StorageFull`) instead of a traceback from deep in a writer.
"""
from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable

import jax
import numpy as np

from ddpg.hashing import file_sha256
from ddpg.training.result import TrainResult


# Where a write fails for want of room: the disk is full, or the user's quota is spent.
_NO_ROOM = (errno.ENOSPC, errno.EDQUOT)


class StorageFull(RuntimeError):
    """A results or work folder has no room left for a file being written."""


def _no_room(error: BaseException, folder: Path, name: str) -> StorageFull | None:
    if isinstance(error, OSError) and error.errno in _NO_ROOM:
        return StorageFull(f"{folder}: no space left on the device to write {name}; nothing "
                           "half-written was left, earlier files are as they were (free some "
                           "space, then run the same command again: it resumes)")
    return None


def write_file_atomic(path: Path, write: Callable, binary: bool = False,
                      prefix: str | None = None, suffix: str = "") -> None:
    """`write(f)` fills a temporary file beside `path`, which then replaces it by a rename:
    a killed writer leaves at most a ``.tmp-*`` file, never a half-written `path`; a writer
    that fails (a full disk, say) leaves not even that."""
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=prefix or path.name + ".tmp-", suffix=suffix,
                                   dir=path.parent)
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException as error:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        full = _no_room(error, path.parent, path.name)
        if full is not None:
            raise full from None
        raise


def is_complete(folder: Path) -> bool:
    try:
        return json.loads((Path(folder) / "manifest.json").read_text())["status"] == "complete"
    except (OSError, ValueError, KeyError):
        return False


# The networks a stored result keeps: what acts (DDPG's policy, DQN's Q-network). The
# critic only served training; leaving it out halves a result's size.
NETWORKS = ("actor", "q", "phi")  # phi: the layer a shared-phi actor reads first


def _path_name(path) -> str:
    return "/".join(str(getattr(p, "key", getattr(p, "name", p))) for p in path)


def flatten_params(tree) -> dict[str, np.ndarray]:
    """Name -> array for the networks of an agent state (replay and optimisers left out)."""
    out = {}
    for name in NETWORKS:
        network = getattr(tree, name, None)
        if network is None:
            continue
        for path, leaf in jax.tree_util.tree_flatten_with_path(network)[0]:
            out[f"{name}/{_path_name(path)}"] = np.asarray(leaf)
    return out


def restore_params(template, arrays, trial: int):
    """`template` (an agent state) with its acting network replaced by trial `trial` of
    `arrays`; everything else (the critic included) stays the template's."""
    replaced = {}
    for name in NETWORKS:
        network = getattr(template, name, None)
        if network is None:
            continue
        leaves, treedef = jax.tree_util.tree_flatten_with_path(network)
        values = [jax.numpy.asarray(arrays[f"{name}/{_path_name(path)}"][trial], leaf.dtype)
                  for path, leaf in leaves]
        replaced[name] = jax.tree_util.tree_unflatten(treedef, values)
    return template._replace(**replaced)


def write_run(folder: Path, config: dict, result: TrainResult, manifest: dict) -> Path:
    """Write a complete run folder atomically; an existing folder is replaced."""
    writers = {"config.json": lambda p: p.write_text(json.dumps(config, indent=2, sort_keys=True)),
               "metrics.npz": lambda p: np.savez_compressed(p, **result.arrays())}
    if result.final_state is not None:
        writers["final_params.npz"] = lambda p: np.savez_compressed(
            p, **flatten_params(result.final_state))
    return write_checksummed_folder(folder, writers, manifest)


def write_checksummed_folder(folder: Path, writers: dict, manifest: dict) -> Path:
    """Write each file (name -> writer(path)) into a temporary sibling folder, record their
    sizes and SHA-256 in ``manifest.json`` (``files``, with ``status: complete``), and
    rename the folder into place (`write_folder_atomic`)."""
    def write(tmp: Path):
        files = {}
        for name, writer in writers.items():
            writer(tmp / name)
            files[name] = {"bytes": (tmp / name).stat().st_size,
                           "sha256": file_sha256(tmp / name)}
        (tmp / "manifest.json").write_text(json.dumps(
            {**manifest, "files": files, "status": "complete"}, indent=2, sort_keys=True))

    return write_folder_atomic(folder, write)


def write_folder_atomic(folder: Path, write) -> Path:
    """`write(tmp)` fills a temporary sibling folder, which then replaces `folder` by
    renames: a killed writer leaves at most a ``.tmp-*`` folder, never a half-written one."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=folder.name + ".tmp-", dir=folder.parent))
    # mkdtemp makes the folder private; a result is as readable as the folder it lands in.
    tmp.chmod(folder.parent.stat().st_mode & 0o777)
    try:
        write(tmp)
        if folder.exists():
            old = folder.with_name(folder.name + f".old-{os.getpid()}")
            folder.rename(old)
            tmp.rename(folder)
            shutil.rmtree(old)
        else:
            tmp.rename(folder)
    except BaseException as error:
        shutil.rmtree(tmp, ignore_errors=True)
        full = _no_room(error, folder.parent, folder.name)
        if full is not None:
            raise full from None
        raise
    return folder


def read_metrics(folder: Path) -> dict[str, np.ndarray]:
    with np.load(Path(folder) / "metrics.npz") as data:
        return {k: data[k] for k in data.files}
