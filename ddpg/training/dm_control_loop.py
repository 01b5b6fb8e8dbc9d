"""The host loop: the same agent functions, on dm_control's reference environment.

MuJoCo C steps the physics on the host; `explore`, and `store` followed by `learn`,
are each one jitted call per step. Seeds run one after another. The result has the
layout of the fast path's, so the two backends are interchangeable downstream.
"""
from __future__ import annotations

import functools
import math
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ddpg.agents.agent import Agent
from ddpg.agents.replay import Transition
from ddpg.training.result import History, TrainResult
from ddpg.training.run_config import RunConfig
from ddpg.training.seed_layout import seed_keys
from tasks.cartpole_dm import make_environment
from tasks.config import TaskConfig


def _seed_int(key) -> int:
    """A NumPy seed for dm_control's RandomState, drawn from a JAX key."""
    return int(jax.random.randint(key, (), 0, 2**31 - 1))


def greedy_action(agent: Agent):
    """The deterministic test policy as one jitted call: (state, obs) -> env action."""
    return jax.jit(lambda s, o: agent.env_action(agent.greedy(s, o)))


def evaluate_dm(agent: Agent, agent_state, task: TaskConfig, episodes: int, seed: int,
                greedy=None):
    """Test episodes of the deterministic policy; the same starts for the same seed."""
    env = make_environment(task, seed=seed)
    greedy = greedy or greedy_action(agent)
    returns, first = [], None
    for e in range(episodes):
        ts = env.reset()
        total, rows = 0.0, []
        while not ts.last():
            s = env.task.state(env.physics)
            a = np.asarray(greedy(agent_state, jnp.asarray(ts.observation)))
            ts = env.step(a)
            total += ts.reward
            rows.append((float(np.clip(a[0], -1, 1)), s[0], s[1] / math.pi))
        returns.append(total)
        if e == 0:
            first = np.asarray(rows, np.float32)
    return np.asarray(returns, np.float32), first


def train_dm_control(agent: Agent, task: TaskConfig, run: RunConfig,
                     progress: Callable[[int], None] | None = None) -> TrainResult:
    # Donating the state lets XLA update the replay memory in place, not copy it each step.
    explore = jax.jit(agent.explore, donate_argnums=0)
    end_episode = jax.jit(agent.end_episode, donate_argnums=0)

    @functools.partial(jax.jit, donate_argnums=0)
    def store_and_learn(state, transition):
        return agent.learn(agent.store(state, transition))

    store = jax.jit(agent.store, donate_argnums=0)
    greedy = greedy_action(agent)
    per_seed, final_states = [], []
    for seed in run.seeds:
        k_agent, k_env, k_eval = seed_keys(seed)
        env = make_environment(task, seed=_seed_int(k_env))
        eval_seed = _seed_int(k_eval)
        state = agent.init(k_agent)
        history = History([], [], [], [])
        r, tr = evaluate_dm(agent, state, task, run.eval_episodes, eval_seed, greedy)
        history.test_returns.append(r)
        history.test_trajectories.append(tr)
        ts = env.reset()
        episode_return, chunk_metrics, chunk_returns = 0.0, [], []
        for t in range(run.total_steps):
            obs = jnp.asarray(ts.observation)
            action, state = explore(state, obs)
            ts = env.step(np.asarray(agent.env_action(action)))
            transition = Transition(obs, action, jnp.float32(ts.reward),
                                    jnp.asarray(ts.observation), jnp.bool_(ts.last()))
            if t + 1 >= agent.learning_starts:
                state, m = store_and_learn(state, transition)
                chunk_metrics.append(m)
            else:
                state = store(state, transition)
            episode_return += ts.reward
            if ts.last():
                chunk_returns.append(episode_return)
                episode_return = 0.0
                state = end_episode(state, True)
                ts = env.reset()
            if (t + 1) % run.eval_every == 0:
                # eval_every is a multiple of the episode length: chunks hold whole episodes.
                history.train_returns.append(chunk_returns)
                history.metrics.append(_chunk_means(chunk_metrics, agent, state))
                chunk_metrics, chunk_returns = [], []
                r, tr = evaluate_dm(agent, state, task, run.eval_episodes, eval_seed, greedy)
                history.test_returns.append(r)
                history.test_trajectories.append(tr)
                if progress is not None:
                    progress(run.eval_every)
        per_seed.append(history)
        final_states.append(jax.device_get(state))

    return History.of_seeds(per_seed).to_result(
        run.eval_every, final_state=jax.tree_util.tree_map(lambda *xs: np.stack(xs), *final_states))


def _chunk_means(chunk_metrics, agent, state):
    if chunk_metrics:
        return {k: float(np.mean([float(m[k]) for m in chunk_metrics])) for k in chunk_metrics[0]}
    shapes = jax.eval_shape(lambda s: agent.learn(s)[1], state)
    return {k: float("nan") for k in shapes}
