import os

os.environ.setdefault("MUJOCO_GL", "egl")
# No persistent compilation cache in the tests (DDPG_COMPILATION_CACHE=DIR to use one):
# in the full suite, reading back a pmapped program that this process had itself compiled
# and cached crashed inside XLA's deserialisation (a segfault, in test_store, three runs
# out of three; never in a file run alone). Programs still compile once per process.
os.environ.setdefault("DDPG_COMPILATION_CACHE", "off")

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
