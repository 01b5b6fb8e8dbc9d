"""The key of a stored result: a hash of its resolved settings, canonically written, and
the one place where a declared run (an experiment, an analysis) gets its hash and command."""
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


class Declared:
    """What every declared run shares: a hash of its `config_dict()` (the key of its stored
    result) and the command that produces it. A subclass gives `name`, `config_dict()` and
    `command_verb` (``run`` or ``analyse``); `command_options` adds to the command."""

    command_verb = "run"

    def config_dict(self) -> dict:
        raise NotImplementedError

    @property
    def command_options(self) -> str:
        return ""

    @property
    def config_hash(self) -> str:
        """Changes with any field of the resolved config (not with title or figure)."""
        return config_hash(self.config_dict())

    @property
    def command(self) -> str:
        return f"python -m ddpg {self.command_verb} {self.name}{self.command_options}"
