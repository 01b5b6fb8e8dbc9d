"""The fast path: a whole training run on the MJX twin, compiled, seeds vmapped.

A chunk of `eval_every` steps is one `lax.scan`; inside it the seeds are vmapped at
every step, so that the tests on the step shared by all seeds (still warming up? end
of an episode?) stay real branches (`lax.cond`): the warm-up computes no update and
no step computes a reset it does not use. The host only sees chunk boundaries: there it
evaluates, reports progress and checkpoints.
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
    rng: jax.Array  # for the environment's resets


def seed_keys(seed: int):
    """The keys of one trial: agent, training environment, evaluation starts."""
    return jax.random.split(jax.random.PRNGKey(seed), 3)


def make_functions(agent: Agent, env: CartPoleMJX, run: RunConfig):
    """Three jitted functions over carries batched over seeds:

    init(agent_keys, env_keys) -> carry; chunk(carry, t0) -> (carry, (train returns,
    mean metrics)) for the `eval_every` steps from step t0; evaluate(carry, eval_keys) ->
    (test returns, first test trajectory)."""
    chunk_size = run.eval_every
    episode_length = env.episode_length

    def init_one(k_agent, k_env):
        k_env, k_reset = jax.random.split(k_env)
        env_state = env.reset(k_reset)
        return SeedCarry(agent.init(k_agent), env_state, env.observe(env_state), k_env)

    def act_one(carry: SeedCarry):
        """Algorithm lines 5-7: act, step the environment, store the transition."""
        action, agent_state = agent.explore(carry.agent, carry.obs)
        env_state, next_obs, reward, _ = env.step(carry.env, agent.env_action(action))
        agent_state = agent.store(agent_state, Transition(carry.obs, action, reward, next_obs))
        return SeedCarry(agent_state, env_state, next_obs, carry.rng), reward

    def restart_one(carry: SeedCarry):
        """A new episode: a fresh start state, and the exploration noise back to zero."""
        rng, k_reset = jax.random.split(carry.rng)
        env_state = env.reset(k_reset)
        return SeedCarry(agent.end_episode(carry.agent, True), env_state, env.observe(env_state), rng)

    # The structure of `learn`'s metrics, for the branch that does not learn.
    metric_shapes = jax.eval_shape(
        lambda k: agent.learn(agent.init(k))[1], jax.random.PRNGKey(0))

    def skip_learning(agent_state):
        return agent_state, jax.tree_util.tree_map(
            lambda s: jnp.zeros(s.shape, s.dtype), metric_shapes)

    def chunk(carry, t0):
        def body(c, t):
            c, reward = jax.vmap(act_one)(c)
            # Episodes have one constant length and start together, so every seed ends
            # its episode at the same step: the restart is a branch, not a select.
            c = jax.lax.cond((t + 1) % episode_length == 0, jax.vmap(restart_one), lambda x: x, c)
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


class History(NamedTuple):
    """What a run has gathered so far, one entry per evaluation or chunk."""
    test_returns: list
    test_trajectories: list
    train_returns: list
    metrics: list


def train_mjx(agent: Agent, env: CartPoleMJX, run: RunConfig,
              progress: Callable[[int], None] | None = None, checkpointer=None) -> TrainResult:
    """Train one trial per seed, all seeds at once, and test every `eval_every` steps.

    With a `checkpointer` (see `ddpg.store.Checkpointer`) the run saves its carry and
    history at chunk boundaries and resumes from the last save; on the CPU a resumed run
    ends bit-identical to an uninterrupted one."""
    init, chunk, evaluate = make_functions(agent, env, run)
    keys = jnp.stack([seed_keys(s) for s in run.seeds])  # (S, 3, 2)
    eval_keys = keys[:, 2]
    carry = init(keys[:, 0], keys[:, 1])
    restored = checkpointer.load(carry) if checkpointer is not None else None
    if restored is not None:
        done_chunks, carry, history = restored
        if progress is not None:
            progress(done_chunks * run.eval_every)
    else:
        done_chunks = 0
        returns, trajs = evaluate(carry, eval_keys)
        history = History([np.asarray(returns)], [np.asarray(trajs)], [], [])
    for i in range(done_chunks, run.total_steps // run.eval_every):
        carry, (chunk_returns, chunk_metrics) = chunk(carry, jnp.int32(i * run.eval_every))
        returns, trajs = evaluate(carry, eval_keys)
        history.test_returns.append(np.asarray(returns))
        history.test_trajectories.append(np.asarray(trajs))
        history.train_returns.append(np.asarray(chunk_returns))
        history.metrics.append({k: np.asarray(v) for k, v in chunk_metrics.items()})
        if checkpointer is not None:
            checkpointer.save(i + 1, carry, history)
        if progress is not None:
            progress(run.eval_every)
    return TrainResult(
        eval_steps=np.arange(run.num_evaluations) * run.eval_every,
        test_returns=np.stack(history.test_returns, 1),
        test_trajectories=np.stack(history.test_trajectories, 1),
        train_returns=np.concatenate(history.train_returns, axis=1),
        train_metrics={k: np.stack([m[k] for m in history.metrics], 1) for k in history.metrics[0]},
        final_state=jax.device_get(carry.agent))
