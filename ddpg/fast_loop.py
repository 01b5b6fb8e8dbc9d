"""The fast path: a whole training run on the MJX twin, compiled, seeds vmapped.

A chunk of `eval_every` steps is one `lax.scan`; inside it the seeds are vmapped at
every step, so that the warm-up test (`lax.cond` on the step shared by all seeds)
stays a real branch and the warm-up runs without computing any update. The host
only sees chunk boundaries: there it evaluates, reports progress and could checkpoint.
"""
from __future__ import annotations

import math
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ddpg.agent import Agent
from ddpg.replay import Transition
from ddpg.result import TrainResult
from ddpg.run_config import RunConfig
from tasks.cartpole_mjx import CartPoleMJX, EnvState


class SeedCarry(NamedTuple):
    agent: Any
    env: EnvState
    obs: jax.Array
    episode_return: jax.Array
    rng: jax.Array  # for the environment's resets


def _tree_where(flag, a, b):
    return jax.tree_util.tree_map(lambda x, y: jnp.where(flag, x, y), a, b)


def seed_keys(seed: int):
    """The keys of one trial: agent, training environment, evaluation starts."""
    return jax.random.split(jax.random.PRNGKey(seed), 3)


def make_functions(agent: Agent, env: CartPoleMJX, run: RunConfig):
    """init(agent_keys, env_keys) -> carry; chunk(carry, t0) -> (carry, info); evaluate(carry) -> (returns, traj).

    All act on carries batched over seeds; `chunk` and `evaluate` are jitted."""
    chunk_size = run.eval_every
    episode_length = env.episode_length

    def init_one(k_agent, k_env):
        k_env, k_reset = jax.random.split(k_env)
        env_state = env.reset(k_reset)
        return SeedCarry(agent.init(k_agent), env_state, env.observe(env_state),
                         jnp.zeros((), jnp.float32), k_env)

    def act_one(carry: SeedCarry):
        """Algorithm lines 5-7: act, step the environment, store; restart finished episodes."""
        action, agent_state = agent.explore(carry.agent, carry.obs)
        env_state, next_obs, reward, done = env.step(carry.env, agent.env_action(action))
        agent_state = agent.store(agent_state, Transition(carry.obs, action, reward, next_obs))
        rng, k_reset = jax.random.split(carry.rng)
        fresh = env.reset(k_reset)
        env_state = _tree_where(done, fresh, env_state)
        obs = jnp.where(done, env.observe(fresh), next_obs)
        agent_state = agent.end_episode(agent_state, done)
        episode_return = jnp.where(done, 0.0, carry.episode_return + reward)
        return SeedCarry(agent_state, env_state, obs, episode_return, rng), reward

    # The structure of `learn`'s metrics, for the branch that does not learn.
    metric_shapes = jax.eval_shape(
        lambda k: agent.learn(agent.init(k))[1], jax.random.PRNGKey(0))

    def skip_learning(agent_state):
        return agent_state, jax.tree_util.tree_map(
            lambda s: jnp.zeros(s.shape, s.dtype), metric_shapes)

    def chunk(carry, t0):
        def body(c, t):
            c, reward = jax.vmap(act_one)(c)
            # t + 1 transitions are now stored; learn (lines 8-13) once they reach
            # learning_starts. The step is shared by all seeds, so this is a real branch.
            learning = t + 1 >= agent.learning_starts
            agent_state, metrics = jax.lax.cond(
                learning, jax.vmap(agent.learn), jax.vmap(skip_learning), c.agent)
            return c._replace(agent=agent_state), (reward, metrics, learning)

        carry, (rewards, metrics, learning) = jax.lax.scan(
            body, carry, t0 + jnp.arange(chunk_size, dtype=jnp.int32))
        # Chunks hold whole episodes: rewards (chunk, S) -> returns (S, episodes).
        train_returns = rewards.reshape(chunk_size // episode_length, episode_length, -1).sum(1).T
        count = jnp.sum(learning)
        mean_metrics = jax.tree_util.tree_map(
            lambda m: jnp.where(count > 0, jnp.sum(m, 0) / jnp.maximum(count, 1), jnp.nan), metrics)
        return carry, (train_returns, mean_metrics)

    def evaluate_one(carry: SeedCarry, eval_key):
        keys = jax.random.split(eval_key, run.eval_episodes)

        def episode(key):
            env_state = env.reset(key)

            def body(es, _):
                s = env.state(es)
                a = agent.env_action(agent.greedy(carry.agent, env.observe(es)))
                es, _, r, _ = env.step(es, a)
                return es, (r, jnp.stack([a[0], s[0], s[1] / math.pi]))

            _, (rewards, traj) = jax.lax.scan(body, env_state, None, length=episode_length)
            return rewards.sum(), traj

        returns, trajs = jax.vmap(episode)(keys)
        return returns, trajs[0]

    init = jax.jit(jax.vmap(init_one))
    chunk = jax.jit(chunk, donate_argnums=0)
    evaluate = jax.jit(jax.vmap(evaluate_one))
    return init, chunk, evaluate


def train_mjx(agent: Agent, env: CartPoleMJX, run: RunConfig,
              progress: Callable[[int], None] | None = None) -> TrainResult:
    """Train one trial per seed, all seeds at once, and test at every `eval_every` steps."""
    init, chunk, evaluate = make_functions(agent, env, run)
    keys = jnp.stack([seed_keys(s) for s in run.seeds])  # (S, 3, 2)
    carry = init(keys[:, 0], keys[:, 1])
    eval_keys = keys[:, 2]
    returns, trajs = evaluate(carry, eval_keys)
    test_returns, test_trajs, train_returns, metrics = [returns], [trajs], [], []
    for i in range(run.total_steps // run.eval_every):
        carry, (chunk_returns, chunk_metrics) = chunk(carry, jnp.int32(i * run.eval_every))
        returns, trajs = evaluate(carry, eval_keys)
        test_returns.append(returns)
        test_trajs.append(trajs)
        train_returns.append(chunk_returns)
        metrics.append(chunk_metrics)
        if progress is not None:
            jax.block_until_ready(returns)
            progress(run.eval_every)
    stack = lambda xs, axis: np.stack([np.asarray(x) for x in xs], axis=axis)
    return TrainResult(
        eval_steps=np.arange(run.num_evaluations) * run.eval_every,
        test_returns=stack(test_returns, 1),
        test_trajectories=stack(test_trajs, 1),
        train_returns=np.concatenate([np.asarray(r) for r in train_returns], axis=1),
        train_metrics={k: stack([m[k] for m in metrics], 1) for k in metrics[0]},
        final_state=jax.device_get(carry.agent))
