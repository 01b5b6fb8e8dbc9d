"""Every result committed under results/ loads as current: its config hash is the one the
registry resolves today (so no move, rename or default change has made it stale), and
every file matches its manifest's checksum. A refactor that changed a hash would throw
away days of compute; this fails first."""
import pytest

from ddpg.experiments import analysis_run, store
from ddpg.experiments.registry import REPO_ROOT, load_registry

COMMITTED = REPO_ROOT / "results"
PROFILES = ("full", "pilot")


def _committed_experiments():
    registry = load_registry(REPO_ROOT / "experiments.yaml")
    found = [(p, f.name) for p in PROFILES if (COMMITTED / p).is_dir()
             for f in sorted((COMMITTED / p).iterdir())
             if f.is_dir() and not f.name.startswith(".")]
    return registry, found


def test_every_committed_experiment_result_is_current_and_whole(monkeypatch):
    monkeypatch.setenv("DDPG_RESULTS", str(COMMITTED))
    registry, found = _committed_experiments()
    if not found:
        pytest.skip("no committed results in this checkout")
    problems = []
    for profile, name in found:
        if name not in registry.experiments:
            problems.append(f"{profile}/{name}: no longer declared in experiments.yaml")
            continue
        seen = store.inspect(registry.resolve(name, profile))
        if seen.state not in ("done", "partial"):
            problems.append(f"{profile}/{name}: {seen.state} {seen.problem or ''}")
    assert not problems, "\n".join(problems)


def test_every_committed_analysis_is_current(monkeypatch):
    monkeypatch.setenv("DDPG_RESULTS", str(COMMITTED))
    registry = load_registry(REPO_ROOT / "experiments.yaml")
    folders = sorted(p.name for p in (COMMITTED / "analysis").iterdir() if p.is_dir()) \
        if (COMMITTED / "analysis").is_dir() else []
    if not folders:
        pytest.skip("no committed analyses in this checkout")
    stale = [name for name in folders if name not in registry.analyses
             or analysis_run.load(registry.resolve_analysis(name)) is None]
    assert not stale, stale
