import os

os.environ.setdefault("MUJOCO_GL", "egl")
# No persistent compilation cache in the tests (DDPG_COMPILATION_CACHE=DIR to use one):
# in the full suite, loading a pmapped training program from the cache crashed inside
# XLA's deserialisation (a segfault under jax's get_executable_and_time, in the same test
# of test_store, three full runs out of three; never when that file ran alone). Programs
# still compile once per process.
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
