"""DQN, the thesis's Algorithm 1, on a discretised action set.

Line 5 is `explore` (epsilon-greedy on argmax_a Q(s, a | theta)), line 7 `store`,
line 8 `learn`, line 9 `losses.dqn_target` with the low-pass target network, line 10
the gradient step on the mean squared TD error, line 11 the update theta' <- LP(theta).
The actions are `num_actions` evenly spaced forces in [-1, 1]; the memory stores their
indices.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from ddpg.agents import losses, networks, replay
from ddpg.agents.agent import Agent, keep_only, learn_from_replay, learning_starts
from ddpg.agents.config import DQNConfig
from ddpg.agents.networks import Network, copy_tree, soft_update


class DQNState(NamedTuple):
    q: Network
    q_target: Network
    opt: optax.OptState
    replay: replay.Replay
    rng: jax.Array
    step: jax.Array  # transitions stored so far, int32


def action_values(config: DQNConfig) -> jax.Array:
    return jnp.linspace(-1.0, 1.0, config.num_actions, dtype=jnp.float32)


def epsilon(config: DQNConfig, step):
    """Linear decay from epsilon_start to epsilon_end over epsilon_decay_steps."""
    frac = jnp.clip(step / config.epsilon_decay_steps, 0.0, 1.0)
    return config.epsilon_start + frac * (config.epsilon_end - config.epsilon_start)


def make_dqn(config: DQNConfig, observation_size: int) -> Agent:
    q_net = networks.make_q_network(config.hidden, config.num_actions)
    opt = optax.adam(config.learning_rate)
    values = action_values(config)
    example_obs = jnp.zeros((observation_size,), jnp.float32)
    example_action = jnp.zeros((), jnp.int32)

    def init(key) -> DQNState:
        k_q, k_rest = jax.random.split(key)
        params, state = q_net.init(k_q, example_obs[None], True)
        q = Network(params, state)
        example = replay.Transition(example_obs, example_action, jnp.zeros((), jnp.float32),
                                    example_obs, jnp.zeros((), jnp.bool_))
        return DQNState(q=q, q_target=copy_tree(q), opt=opt.init(params),
                        replay=replay.init(config.memory_capacity, example), rng=k_rest,
                        step=jnp.zeros((), jnp.int32))

    def q_values(network: Network, obs):
        return q_net.apply(network.params, network.state, obs, False)[0]

    def greedy(state: DQNState, obs):
        return jnp.argmax(q_values(state.q, obs[None])[0]).astype(jnp.int32)

    def explore(state: DQNState, obs):
        rng, k_explore, k_action = jax.random.split(state.rng, 3)
        random_action = jax.random.randint(k_action, (), 0, config.num_actions, jnp.int32)
        take_random = jax.random.uniform(k_explore) < epsilon(config, state.step)
        action = jnp.where(take_random, random_action, greedy(state, obs))
        return action, state._replace(rng=rng)

    def store(state: DQNState, transition: replay.Transition):
        return state._replace(replay=replay.add(state.replay, transition), step=state.step + 1)

    def targets(state: DQNState, batch: replay.Transition):
        gamma = losses.discounts(config.discount, batch.done, config.time_limit)
        return losses.dqn_target(batch.reward, gamma, q_values(state.q_target, batch.next_obs))

    def update(state: DQNState, batch: replay.Transition):
        y = targets(state, batch)

        def loss_fn(params):
            q_all, _ = q_net.apply(params, state.q.state, batch.obs, True)
            q_tm1 = jnp.take_along_axis(q_all, batch.action[:, None], axis=-1)[:, 0]
            loss = losses.mean_squared_td_error(q_tm1, y)
            return loss + losses.l2_penalty(params, config.weight_decay), (loss, q_tm1)

        grads, (td_loss, q_tm1) = jax.grad(loss_fn, has_aux=True)(state.q.params)
        updates, opt_state = opt.update(grads, state.opt, state.q.params)
        q = Network(optax.apply_updates(state.q.params, updates), state.q.state)
        new_state = state._replace(q=q, opt=opt_state,
                                   q_target=soft_update(state.q_target, q, config.target_update_rate))
        return new_state, {"critic_loss": td_loss, "q_mean": jnp.mean(q_tm1)}

    return Agent(init=init, explore=explore, greedy=greedy,
                 acting=lambda s: keep_only(s, "q"), env_action=lambda a: values[a][None],
                 end_episode=lambda s, done: s, store=store, update=update,
                 learn=learn_from_replay(update, config.batch_size, config.use_replay),
                 targets=targets, example_action=example_action,
                 learning_starts=learning_starts(config.warmup_steps, config.batch_size))
