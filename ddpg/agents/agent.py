"""The interface every agent offers the training loops: a bundle of pure functions.

Both loops (the MJX scan and the dm_control host loop) call only these, so one agent
runs unchanged on both backends. The state is one pytree (params, targets, optimiser
states, replay memory, exploration state, rng, step).
"""
from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax

from ddpg.agents import replay


class Agent(NamedTuple):
    init: Callable[[Any], Any]
    """init(key) -> state."""
    explore: Callable[[Any, Any], tuple]
    """explore(state, obs) -> (action, state): the behaviour policy (noise, epsilon)."""
    greedy: Callable[[Any, Any], Any]
    """greedy(state, obs) -> action: the deterministic test policy."""
    acting: Callable[[Any], Any]
    """acting(state) -> the same state with only what `greedy` reads kept (the rest None):
    `greedy` gives the same actions on it, to the bit, and a loop that calls a jitted
    policy once per step, whose every call flattens its arguments' leaves, pays for a few
    leaves instead of the whole state's (`keep_only`)."""
    env_action: Callable[[Any], Any]
    """env_action(action) -> the continuous action the environment applies."""
    end_episode: Callable[[Any, Any], Any]
    """end_episode(state, done) -> state: where `done`, restart exploration (the OU noise
    returns to zero). Takes a flag so that a jitted loop never selects whole states."""
    store: Callable[[Any, Any], Any]
    """store(state, transition) -> state: put one transition in the memory, count it."""
    learn: Callable[[Any], tuple]
    """learn(state) -> (state, metrics): draw a minibatch and `update` on it."""
    update: Callable[[Any, Any], tuple]
    """update(state, batch) -> (state, metrics): one update on a minibatch, Algorithm 2's
    for DDPG (the critic's gradient step, the actor's, then the soft target updates) and
    Algorithm 1's for DQN."""
    targets: Callable[[Any, Any], Any]
    """targets(state, batch) -> y: the TD targets `update` regresses on."""
    example_action: Any
    """An action of the right shape and dtype (to lay out the replay memory)."""
    learning_starts: int
    """`learn` follows every `store` that brings the count of stored transitions to at
    least this: max(warmup_steps + 1, batch_size)."""


def keep_only(state, *fields):
    """`state` (a NamedTuple) with every field but `fields` set to None."""
    unknown = set(fields) - set(state._fields)
    if unknown:
        raise ValueError(f"fields: must be fields of {type(state).__name__} "
                         f"({', '.join(state._fields)}), got {', '.join(sorted(unknown))}")
    return state._replace(**{f: None for f in state._fields if f not in fields})


def learn_from_replay(update: Callable, batch_size: int, use_replay: bool) -> Callable:
    """`learn` for an agent whose state has `rng` and `replay` (Algorithm 1 line 8,
    Algorithm 2 line 8): split the key, draw a minibatch (`replay.minibatch`), `update`."""
    def learn(state):
        rng, key = jax.random.split(state.rng)
        batch = replay.minibatch(state.replay, key, batch_size, use_replay)
        return update(state._replace(rng=rng), batch)

    return learn


def learning_starts(warmup_steps: int, batch_size: int) -> int:
    """The count of stored transitions from which `learn` follows every `store`: after
    the warm-up, and once a minibatch can be drawn. The +1: the first `warmup_steps`
    steps only fill the memory, so the next store is the first one an update follows."""
    return max(warmup_steps + 1, batch_size)
