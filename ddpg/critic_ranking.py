"""Which action a trained critic ranks highest where its actor acts: a declared analysis
(kind ``critic_ranking``) that reruns the first steps of some trials of an experiment
with the critic kept, and asks it.

A stored result keeps only what acts (`ddpg.outputs.NETWORKS`), so whether a pinned
actor follows a critic that ranks full force highest cannot be read from it. This
analysis trains the named trials of the experiment's full-profile config for `steps`
steps (a seed's run does not depend on the budget: its first `steps` steps are the full
trial's, evaluations included, which the stored test returns let a reader check), or
that config with agent fields changed (``overrides``: the same seeds with one thing
different, a remedy tried), then
runs each final actor for one episode of its task from a start no training run used
(`ddpg.run_config.fresh_start_seed`), and on every state of it evaluates the critic, in
inference mode, on a grid of actions over [-1, 1] and on the actor's own action.
`ddpg.analysis_run` runs and stores it, and `ddpg.dead_critics` reads what it stored;
this module resolves the spec and asks one critic.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ddpg import networks
from ddpg.config import DDPGConfig
from ddpg.hashing import config_hash

# Bumped whenever the measurement changes what a stored result would hold.
VERSION = 1
SPEC_FIELDS = ("kind", "title", "experiment", "overrides", "steps", "trials", "actions")
PROFILE = "full"  # the config whose first steps are rerun


@dataclasses.dataclass(frozen=True)
class CriticRanking:
    """One resolved critic_ranking analysis."""

    name: str
    title: str
    experiment: Any   # ddpg.registry.Experiment, its run cut to `steps` and `trials`
                      # (and its agent changed by the spec's `overrides`, if any)
    steps: int
    trials: tuple[int, ...]
    actions: int      # grid points over [-1, 1], odd so that rest (a = 0) is one

    def config_dict(self) -> dict:
        return {"analysis": self.name, "kind": "critic_ranking", "version": VERSION,
                "experiment": self.experiment.config_dict(), "actions": self.actions}

    @property
    def config_hash(self) -> str:
        return config_hash(self.config_dict())

    @property
    def command(self) -> str:
        return f"python -m ddpg analyse {self.name}"

    @property
    def grid(self) -> np.ndarray:
        return np.linspace(-1.0, 1.0, self.actions, dtype=np.float32)


def resolve(name: str, spec: dict, where: str, registry) -> CriticRanking:
    """Validate one ``critic_ranking`` entry of ``analyses``; errors name the field."""
    def error(field, message):
        return ValueError(f"{where}: analysis {name!r}: {field}: {message}")

    for key in spec:
        if key not in SPEC_FIELDS:
            raise error(key, f"unknown field; allowed: {', '.join(SPEC_FIELDS)}")
    for key in ("experiment", "steps", "trials", "actions"):
        if key not in spec:
            raise error(key, "missing")
    if spec["experiment"] not in registry.experiments:
        raise error("experiment", f"unknown {spec['experiment']!r}; allowed: "
                                  f"{', '.join(registry.names)}")
    experiment = registry.resolve(spec["experiment"], PROFILE)
    if not isinstance(experiment.agent, DDPGConfig):
        raise error("experiment", f"must be a DDPG experiment (a critic to ask), got "
                                  f"{experiment.algorithm} for {spec['experiment']!r}")
    steps, trials, actions = spec["steps"], spec["trials"], spec["actions"]
    run = experiment.run
    if (not isinstance(steps, int) or isinstance(steps, bool) or steps < run.eval_every
            or steps % run.eval_every or steps > run.total_steps):
        raise error("steps", f"must be a multiple of the experiment's eval_every "
                             f"({run.eval_every}) up to its budget ({run.total_steps}), "
                             f"got {steps!r}")
    if (not isinstance(trials, list) or not trials or len(set(trials)) != len(trials)
            or not all(isinstance(t, int) and not isinstance(t, bool) and t in run.seeds
                       for t in trials)):
        raise error("trials", f"must be a list of distinct trials of the full profile "
                              f"(0-{max(run.seeds)}), got {trials!r}")
    if not isinstance(actions, int) or isinstance(actions, bool) or actions < 3 or actions % 2 == 0:
        raise error("actions", f"must be an odd integer >= 3 (the grid holds a = 0), got {actions!r}")
    overrides = spec.get("overrides") or {}
    allowed = [f.name for f in dataclasses.fields(DDPGConfig)]
    if not isinstance(overrides, dict):
        raise error("overrides", f"must map fields of the agent to values, got {overrides!r}")
    for key in overrides:
        if key not in allowed:
            raise error("overrides", f"unknown agent field {key!r}; allowed: {', '.join(allowed)}")
    try:
        agent = dataclasses.replace(experiment.agent, **overrides)
    except (TypeError, ValueError) as failure:
        raise error("overrides", str(failure)) from None
    cut = dataclasses.replace(experiment, agent=agent,
                              run=dataclasses.replace(run, total_steps=steps, seeds=tuple(trials)))
    return CriticRanking(name=name, title=str(spec.get("title", name)), experiment=cut,
                         steps=steps, trials=tuple(trials), actions=actions)


def critic_values(config: DDPGConfig, state, observations: np.ndarray,
                  grid: np.ndarray) -> tuple[np.ndarray, ...]:
    """For one agent state at each observation, (steps, ...): the actor's action, the
    critic's Q at it, and the critic's Q at every action of `grid`; and, per hidden layer
    of the critic, how many of its units are alive (a ReLU output above zero) at some
    (observation, action of the grid); inference mode throughout."""
    action_size = state.actor.params["action"]["b"].shape[-1]
    if action_size != 1:
        raise ValueError(f"critic_values: the grid is over one action dimension, the actor "
                         f"has {action_size}")
    actor = networks.make_actor(config.actor_hidden, action_size, config.batch_norm,
                                config.actor_final_init)
    critic = networks.make_critic(config.critic_hidden, config.batch_norm,
                                  config.critic_final_init, config.critic_action_layer,
                                  activation=config.critic_activation)
    obs = jnp.asarray(observations, jnp.float32)
    action, _ = actor.apply(state.actor.params, state.actor.state, obs, False)
    q_actor, _ = critic.apply(state.critic.params, state.critic.state, obs, action, False)
    steps, points = len(obs), len(grid)
    grid_obs = jnp.repeat(obs, points, axis=0)
    grid_actions = jnp.tile(jnp.asarray(grid)[:, None], (steps, 1))
    q_grid, _ = critic.apply(state.critic.params, state.critic.state, grid_obs, grid_actions,
                             False)
    layers = networks.make_critic(config.critic_hidden, config.batch_norm,
                                  config.critic_final_init, config.critic_action_layer,
                                  hidden_outputs=True, activation=config.critic_activation)
    hidden, _ = layers.apply(state.critic.params, state.critic.state, grid_obs, grid_actions,
                             False)
    alive = np.array([int((np.asarray(h) > 0).any(axis=0).sum()) for h in hidden])
    return (np.asarray(action)[:, 0], np.asarray(q_actor),
            np.asarray(q_grid).reshape(steps, points), alive)
