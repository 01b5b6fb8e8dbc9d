"""The key of a stored result: a hash of its resolved settings, canonically written."""
from __future__ import annotations

import hashlib
import json


def config_hash(config: dict) -> str:
    canonical = json.dumps(config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def file_sha256(path) -> str:
    """The SHA-256 of a file's bytes, read in blocks (results hold files of megabytes)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
