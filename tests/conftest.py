import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest


def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", help="run the slow learning checks")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--run-slow"):
        return
    skip = pytest.mark.skip(reason="slow: pass --run-slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
