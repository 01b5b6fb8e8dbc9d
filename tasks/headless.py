"""MuJoCo's OpenGL backend on a machine without a display.

MuJoCo (through dm_control) picks its OpenGL backend when first imported, from
$MUJOCO_GL; left unset on a Linux machine without a display it tries GLFW and prints an
error about the missing DISPLAY on every command. Imported first by `tasks`, this sets
``egl`` there when libEGL is installed; a value already set is always kept.
"""
from __future__ import annotations

import ctypes.util
import os
import sys

if (sys.platform == "linux" and "MUJOCO_GL" not in os.environ
        and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY")
        and ctypes.util.find_library("EGL")):
    os.environ["MUJOCO_GL"] = "egl"
