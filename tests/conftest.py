import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
import yaml

from ddpg.experiments.registry import REPO_ROOT, load_registry


def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", help="run the slow learning checks")
    parser.addoption("--run-notebooks", action="store_true",
                     help="execute every chapter as a notebook (after make book-smoke, whose "
                          "smoke results they load)")


@pytest.fixture(autouse=True)
def _free_compiled_programs_after_each_test():
    """A test process runs test after test, and every compiled program keeps memory
    mappings of its machine code (about 2,400 for one tiny training run). Kept, they
    reached the kernel's limit (vm.max_map_count, 65,530) in the worker that runs the DQN
    learning test and in test_store.py's process, which then crashed inside XLA while
    loading or storing a program. Each test's programs are dropped after it, as `run --all`
    drops each experiment's; the persistent cache on disk reloads any that a later test
    needs."""
    yield
    from ddpg.training.train import free_compiled_programs

    free_compiled_programs()


def pytest_collection_modifyitems(config, items):
    opt_in = {"slow": "--run-slow", "notebooks": "--run-notebooks"}
    for marker, option in opt_in.items():
        if config.getoption(option):
            continue
        skip = pytest.mark.skip(reason=f"{marker}: pass {option}")
        for item in items:
            if marker in item.keywords:
                item.add_marker(skip)


def tiny_yaml(*, seeds: int, steps: int, eval_every: int, hidden: int, batch_size: int,
              replay_capacity: int, warmup_steps: int, episode_length: int,
              other_profile: str = "", dqn: bool = False) -> str:
    """An experiments.yaml of tiny networks and short episodes, for tests that run the
    whole pipeline in seconds: a smoke profile (and `other_profile`, a YAML mapping, if
    given), the DDPG experiment ``tiny`` and, with `dqn`, the DQN experiment ``tiny_dqn``."""
    text = f"""
profiles:
  smoke: {{seeds: {seeds}, steps: {steps}, eval_every: {eval_every}, eval_episodes: 1}}
"""
    if other_profile:
        text += f"  other: {other_profile}\n"
    text += f"""experiments:
  tiny:
    figure: "test"
    algorithm: ddpg
    overrides: {{actor_hidden: [{hidden}, {hidden}], critic_hidden: [{hidden}, {hidden}],
                batch_size: {batch_size}, replay_capacity: {replay_capacity},
                warmup_steps: {warmup_steps}}}
    task: {{episode_length: {episode_length}}}
    budget: {steps}
"""
    if dqn:
        text += f"""  tiny_dqn:
    figure: "test"
    algorithm: dqn
    overrides: {{hidden: [{hidden}], batch_size: {batch_size}, replay_capacity: {replay_capacity},
                warmup_steps: {warmup_steps}}}
    task: {{episode_length: {episode_length}}}
    budget: {steps}
"""
    return text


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
