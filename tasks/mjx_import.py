"""MJX, imported without its notice about an optional backend.

MuJoCo's MJX prints "Failed to import warp" and "Failed to import mujoco_warp" on import
when NVIDIA Warp (an optional GPU backend that this project does not use) is missing:
noise under every code cell of the book and every command. Those two lines are dropped;
anything else MJX prints on import passes through.
"""
from __future__ import annotations

import contextlib
import io

NOTICES = ("Failed to import warp:", "Failed to import mujoco_warp:")

_printed = io.StringIO()
with contextlib.redirect_stdout(_printed):
    from mujoco import mjx  # noqa: E402
for _line in _printed.getvalue().splitlines():
    if not _line.startswith(NOTICES):
        print(_line)

__all__ = ["mjx"]
