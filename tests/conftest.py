import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
import yaml

from ddpg.registry import REPO_ROOT, load_registry


def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", help="run the slow learning checks")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--run-slow"):
        return
    skip = pytest.mark.skip(reason="slow: pass --run-slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def tiny_registry(tmp_path, monkeypatch):
    """Makes a registry from a test's own experiments.yaml, with a results store and a
    compilation cache of its own: processes a test starts (and may kill) compile into that
    cache, since a write cut short could leave a truncated entry, and XLA crashes on
    reading one."""
    def make(yaml_text: str):
        path = tmp_path / "experiments.yaml"
        path.write_text(yaml_text)
        monkeypatch.setenv("DDPG_EXPERIMENTS", str(path))
        monkeypatch.setenv("DDPG_RESULTS", str(tmp_path / "results"))
        monkeypatch.setenv("DDPG_COMPILATION_CACHE", str(tmp_path / "xla"))
        return load_registry(path)
    return make


@pytest.fixture
def declared_registry(tiny_registry):
    """Makes a registry from the declared experiments.yaml as `edit` (a function that
    changes its parsed spec in place) leaves it, through `tiny_registry`."""
    def make(edit):
        spec = yaml.safe_load(open(REPO_ROOT / "experiments.yaml"))
        edit(spec)
        return tiny_registry(yaml.safe_dump(spec))
    return make
