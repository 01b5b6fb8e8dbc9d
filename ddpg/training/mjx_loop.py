"""The fast path: a whole training run on the MJX twin, compiled, seeds side by side.

A chunk of `eval_every` steps is one `lax.scan` of one seed's training: a scan of whole
episodes, each a scan of its steps and then the restart, since every episode has one
length and every seed of a run shares its step count. The warm-up computes no update: a
chunk that starts in it tests each step with a real branch (`lax.cond`); a chunk whose
first step learns is a second program without it, which XLA compiles with fewer copies of
the agent's state per step (a few per cent faster, the same numbers to the bit). The seeds are laid out
over the devices by `ddpg.training.seed_layout` (`pmap` across devices; `lax.map` on
the CPU, `vmap` on an accelerator, within one).
The host only sees chunk boundaries: there it evaluates, reports progress and
checkpoints.
"""
from __future__ import annotations

import math
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ddpg.agents.agent import Agent
from ddpg.agents.replay import Transition
from ddpg.training.result import History, TrainResult
from ddpg.training.run_config import RunConfig
from ddpg.training.seed_layout import SeedLayout, seed_keys, seed_layout
from tasks.cartpole_mjx import CartPoleMJX, EnvState


class SeedCarry(NamedTuple):
    agent: Any
    env: EnvState
    obs: jax.Array
    rng: jax.Array  # for the environment's resets


def make_seed_functions(agent: Agent, env: CartPoleMJX, run: RunConfig):
    """The three functions of one seed, unjitted:

    init(agent_key, env_key) -> carry; chunk(carry, t0) -> (carry, (train returns,
    mean metrics)) for the `eval_every` steps from step t0; evaluate(carry, eval_key) ->
    (test returns, first test trajectory)."""
    chunk_size = run.eval_every
    episode_length = env.episode_length

    def init(k_agent, k_env):
        k_env, k_reset = jax.random.split(k_env)
        env_state = env.reset(k_reset)
        return SeedCarry(agent.init(k_agent), env_state, env.observe(env_state), k_env)

    def act(carry: SeedCarry):
        """Algorithm lines 5-7: act, step the environment, store the transition."""
        action, agent_state = agent.explore(carry.agent, carry.obs)
        env_state, next_obs, reward, done = env.step(carry.env, agent.env_action(action))
        agent_state = agent.store(agent_state, Transition(carry.obs, action, reward, next_obs, done))
        return SeedCarry(agent_state, env_state, next_obs, carry.rng), reward

    def restart(carry: SeedCarry):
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

    def chunk(carry, t0, every_step_learns: bool = False):
        def step(c, t):
            c, reward = act(c)
            # t + 1 transitions are now stored; learn (lines 8-13) once they reach
            # learning_starts.
            learning = t + 1 >= agent.learning_starts
            if every_step_learns:
                # No branch where the caller knows every step learns: XLA gives a branch's
                # result a buffer of its own, and copied prioritized replay's 4 MB sum tree
                # out of it back into the loop's state at every step.
                agent_state, metrics = agent.learn(c.agent)
            else:
                agent_state, metrics = jax.lax.cond(learning, agent.learn, skip_learning,
                                                    c.agent)
            return c._replace(agent=agent_state), (reward, metrics, learning)

        def episode(c, first):
            # Chunks hold whole episodes, of one length, which all seeds start together: an
            # episode is a scan of its steps, then the restart, with no branch per step.
            c, outputs = jax.lax.scan(step, c, first + jnp.arange(episode_length, dtype=jnp.int32))
            return restart(c), outputs

        firsts = t0 + episode_length * jnp.arange(chunk_size // episode_length, dtype=jnp.int32)
        carry, (rewards, metrics, learning) = jax.lax.scan(episode, carry, firsts)
        # rewards (episodes, episode_length) -> returns (episodes,); the rest per step.
        train_returns = rewards.sum(1)
        metrics, learning = jax.tree_util.tree_map(
            lambda m: m.reshape((chunk_size,) + m.shape[2:]), (metrics, learning))
        count = jnp.sum(learning)
        mean_metrics = jax.tree_util.tree_map(
            lambda m: jnp.where(count > 0, jnp.sum(m, 0) / jnp.maximum(count, 1), jnp.nan), metrics)
        return carry, (train_returns, mean_metrics)

    def evaluate(carry: SeedCarry, eval_key):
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

        returns, trajs = jax.lax.map(episode, keys)
        return returns, trajs[0]

    return init, chunk, evaluate


def make_functions(agent: Agent, env: CartPoleMJX, run: RunConfig, layout: SeedLayout):
    """The seed functions compiled for `layout`: arguments and results carry the
    layout's (devices, per_device) leading axes (see `SeedLayout.to_devices`)."""
    init, chunk, evaluate = make_seed_functions(agent, env, run)
    devices = layout.devices

    def compiled_chunk(every_step_learns: bool):
        return jax.pmap(layout.over_seeds(lambda c, t0: chunk(c, t0, every_step_learns),
                                          (0, None)),
                        in_axes=(0, None), donate_argnums=0, devices=devices)

    warming, learning = compiled_chunk(False), compiled_chunk(True)

    def any_chunk(carry, t0):
        """The chunk from step t0: the branch-free program once its first step learns (then
        all do), which computes the same numbers faster; each is compiled on first use."""
        return (learning if int(t0) + 1 >= agent.learning_starts else warming)(carry, t0)

    any_chunk.warming, any_chunk.learning = warming, learning  # each program, for tests
    return (jax.pmap(layout.over_seeds(init), devices=devices), any_chunk,
            jax.pmap(layout.over_seeds(evaluate), devices=devices))


def train_mjx(agent: Agent, env: CartPoleMJX, run: RunConfig,
              progress: Callable[[int], None] | None = None, checkpointer=None,
              layout: SeedLayout | None = None) -> TrainResult:
    """Train one trial per seed, all seeds at once, and test every `eval_every` steps.

    With a `checkpointer` (see `ddpg.training.checkpoint.Checkpointer`) the run saves its carry and
    history at chunk boundaries, seeds first (whatever the layout), and resumes from the
    last save; on the CPU a resumed run ends bit-identical to an uninterrupted one, on
    any number of cores."""
    layout = layout or seed_layout(len(run.seeds))
    init, chunk, evaluate = make_functions(agent, env, run, layout)
    keys = layout.to_devices(np.stack([np.asarray(seed_keys(s)) for s in run.seeds]))  # (D, P, 3, 2)
    eval_keys = keys[:, :, 2]
    carry = init(keys[:, :, 0], keys[:, :, 1])
    restored = checkpointer.load(layout.seed_shapes(carry)) if checkpointer is not None else None
    if restored is not None:
        done_chunks, seed_carry, history = restored
        carry = layout.to_devices(seed_carry)  # host arrays; the first chunk shards them
        if progress is not None:
            progress(done_chunks * run.eval_every)
    else:
        done_chunks = 0
        returns, trajs = layout.to_seeds(evaluate(carry, eval_keys))
        history = History([returns], [trajs], [], [])
    for i in range(done_chunks, run.total_steps // run.eval_every):
        carry, out = chunk(carry, jnp.int32(i * run.eval_every))
        chunk_returns, chunk_metrics = layout.to_seeds(out)
        returns, trajs = layout.to_seeds(evaluate(carry, eval_keys))
        history.test_returns.append(returns)
        history.test_trajectories.append(trajs)
        history.train_returns.append(chunk_returns)
        history.metrics.append(dict(chunk_metrics))
        if checkpointer is not None and checkpointer.due(i + 1):
            checkpointer.save(i + 1, layout.to_seeds(carry), history)
        if progress is not None:
            progress(run.eval_every)
    return history.to_result(run.eval_every, final_state=layout.to_seeds(carry.agent))
