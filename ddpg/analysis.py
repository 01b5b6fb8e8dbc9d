"""Declared analyses: specified in experiments.yaml under ``analyses``, run once with
``python -m ddpg analyse NAME`` (`ddpg.analysis_run`), stored under results/analysis/NAME/
with a manifest, and loaded by the book through `ddpg.experiments.load_analysis`. This
module only resolves and validates them.

``reward_objective`` asks of the task itself (no learning), for every reward, discount and
control step it lists, whether the optimum of the discounted objective swings the pole up
(`tasks.objective`). ``critic_ranking`` asks a learner's critic which action it ranks
highest where its actor acts (`ddpg.critic_ranking`).
"""
from __future__ import annotations

import dataclasses
from typing import Any


from ddpg.hashing import config_hash
from tasks import objective
from tasks.config import TaskConfig
from tasks.rewards import make_reward

# Bumped whenever the search or the scoring changes what a stored result would hold.
ANALYSIS_VERSION = 1
KINDS = ("reward_objective", "critic_ranking")
SPEC_FIELDS = ("kind", "title", "control_timesteps", "episode_seconds", "discounts", "rewards",
               "search", "seed")


@dataclasses.dataclass(frozen=True)
class Analysis:
    """One resolved analysis: its settings and their hash."""

    name: str
    title: str
    control_timesteps: tuple[float, ...]
    episode_seconds: float
    discounts: tuple[float, ...]
    rewards: tuple[tuple[str, tuple[tuple[str, float], ...]], ...]
    search: objective.SearchConfig
    seed: int

    def config_dict(self) -> dict:
        return {"analysis": self.name, "version": ANALYSIS_VERSION,
                "control_timesteps": list(self.control_timesteps),
                "episode_seconds": self.episode_seconds, "discounts": list(self.discounts),
                "rewards": [{"reward": r, "params": dict(p)} for r, p in self.rewards],
                "search": dataclasses.asdict(self.search), "seed": self.seed}

    @property
    def config_hash(self) -> str:
        return config_hash(self.config_dict())

    @property
    def command(self) -> str:
        return f"python -m ddpg analyse {self.name}"

    def task(self, control_timestep: float) -> TaskConfig:
        return TaskConfig(control_timestep=control_timestep,
                          episode_length=int(round(self.episode_seconds / control_timestep)))

    def settings(self) -> list[objective.Setting]:
        """Rewards outermost, discounts innermost: index = reward * len(discounts) + gamma."""
        return [objective.Setting(r, dict(p), g) for r, p in self.rewards for g in self.discounts]


def resolve(name: str, spec: Any, where: str, registry=None):
    """Validate one entry of ``analyses``; errors name the field and what it allows. A
    ``critic_ranking`` analysis names an experiment, which `registry` resolves."""
    def error(field, message):
        return ValueError(f"{where}: analysis {name!r}: {field}: {message}")

    if not isinstance(spec, dict):
        raise error("(entry)", "must be a mapping")
    if spec.get("kind") == "critic_ranking":
        from ddpg import critic_ranking  # it reads results' measures, which need the store

        if registry is None:
            raise error("experiment", "a critic_ranking analysis needs the registry that "
                                      "declares its experiment")
        return critic_ranking.resolve(name, spec, where, registry)
    for key in spec:
        if key not in SPEC_FIELDS:
            raise error(key, f"unknown field; allowed: {', '.join(SPEC_FIELDS)}")
    for key in SPEC_FIELDS:
        if key not in spec and key not in ("title", "search", "seed"):
            raise error(key, "missing")
    if spec["kind"] not in KINDS:
        raise error("kind", f"unknown {spec['kind']!r}; allowed: {', '.join(KINDS)}")
    steps = spec["control_timesteps"]
    if not isinstance(steps, list) or not steps:
        raise error("control_timesteps", "must be a non-empty list of seconds")
    for step in steps:
        try:
            task = TaskConfig(control_timestep=step)
        except ValueError as e:
            raise error("control_timesteps", str(e)) from None
        ratio = spec["episode_seconds"] / task.control_timestep
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise error("episode_seconds", f"must be a whole number of control steps of {step} s")
    discounts = spec["discounts"]
    if not isinstance(discounts, list) or not discounts or not all(
            isinstance(g, (int, float)) and 0 < g <= 1 for g in discounts):
        raise error("discounts", f"must be a non-empty list of numbers in (0, 1], got {discounts!r}")
    rewards = []
    for entry in spec["rewards"] or []:
        if not isinstance(entry, dict) or "reward" not in entry or set(entry) - {"reward", "params"}:
            raise error("rewards", f"each entry needs reward (and optional params), got {entry!r}")
        params = entry.get("params") or {}
        try:
            make_reward(entry["reward"], params)
        except ValueError as e:
            raise error("rewards", str(e)) from None
        rewards.append((entry["reward"], tuple(sorted((k, float(v)) for k, v in params.items()))))
    if not rewards:
        raise error("rewards", "must list at least one reward")
    search_spec = spec.get("search") or {}
    fields = {f.name for f in dataclasses.fields(objective.SearchConfig)}
    for key in search_spec:
        if key not in fields:
            raise error("search", f"unknown field {key!r}; allowed: {', '.join(sorted(fields))}")
    search = objective.SearchConfig(**search_spec)
    if search.elites >= search.population or search.elites < 2:
        raise error("search", "elites must be at least 2 and fewer than population")
    return Analysis(name=name, title=str(spec.get("title", name)),
                    control_timesteps=tuple(float(s) for s in steps),
                    episode_seconds=float(spec["episode_seconds"]),
                    discounts=tuple(float(g) for g in discounts), rewards=tuple(rewards),
                    search=search, seed=int(spec.get("seed", 0)))
