"""An experiment declared from a dict, as the playground chapter does: checked with the
file's own errors, hashed like any other, and stored only in a scratch store."""
import pytest

from ddpg.experiments import loading, store
from ddpg.experiments.registry import REPO_ROOT, load_registry

SPEC = {"figure": "playground", "title": "mine", "algorithm": "ddpg",
        "overrides": {"target_update_rate": 0.01}, "task": {"reward": "swingup"},
        "budget": 20000}
PROFILE = {"mine": {"seeds": 1, "steps": 2000, "eval_every": 1000, "eval_episodes": 1}}


def test_a_declared_dict_resolves_in_its_own_profile_and_leaves_the_file_alone():
    registry = load_registry()
    mine = registry.with_experiment("playground", SPEC, PROFILE)
    e = mine.resolve("playground", "mine")
    assert e.agent.target_update_rate == 0.01 and e.task.reward == "swingup"
    assert e.run.total_steps == 2000 and e.run.seeds == (0,)
    assert "playground" not in registry.experiments and "mine" not in registry.profiles
    # The same dict gives the same hash; a changed field, another.
    again = registry.with_experiment("playground", dict(SPEC), PROFILE).resolve("playground", "mine")
    assert again.config_hash == e.config_hash
    changed = registry.with_experiment(
        "playground", {**SPEC, "overrides": {"target_update_rate": 0.02}}, PROFILE)
    assert changed.resolve("playground", "mine").config_hash != e.config_hash


def test_a_bad_dict_fails_naming_the_field_and_what_it_allows():
    registry = load_registry()
    with pytest.raises(ValueError, match="experiment 'playground': overrides: .*tau"):
        registry.with_experiment("playground", {**SPEC, "overrides": {"tau": 1.0}})
    with pytest.raises(ValueError, match="task: unknown field 'rewards'; allowed: "):
        registry.with_experiment("playground", {**SPEC, "task": {"rewards": "swingup"}})
    with pytest.raises(ValueError, match="missing field 'budget'"):
        registry.with_experiment("playground", {k: v for k, v in SPEC.items() if k != "budget"})
    with pytest.raises(ValueError, match="profile 'mine': seeds: must be an integer >= 1"):
        registry.with_experiment("playground", SPEC, {"mine": {**PROFILE["mine"], "seeds": 0}})


def test_the_scratch_store_is_never_the_committed_results(tmp_path, monkeypatch):
    monkeypatch.delenv("DDPG_RESULTS", raising=False)
    with loading.results_at(tmp_path / "playground") as folder:
        assert store.results_root() == folder
    assert store.results_root() == REPO_ROOT / "results"
    for inside in (REPO_ROOT / "results", REPO_ROOT / "results" / "playground"):
        with pytest.raises(ValueError, match="folder: a scratch store outside"):
            with loading.results_at(inside):
                pass
