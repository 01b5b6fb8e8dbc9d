"""DDPG, the thesis's Algorithm 2, as pure functions over one state pytree.

Line by line: line 5 is `explore` (pi(s) + M_t), lines 6-7 the loop and `store`,
line 8 `learn` (minibatch), line 9 `targets` (`losses.td_target` with the target networks),
and lines 10-13 `weighted_update`, the whole update in one function: the critic step, the
actor step (using the critic just updated, in the algorithm's order), then the soft target
updates (`optax.incremental_update`). `update` and `learn` are thin wrappers around it.

With `replay_sampling` ``prioritized`` (the thesis's future work), line 8 draws in
proportion to the last TD errors (`prioritized`), and lines 10 and 11 weigh each
transition by its importance weight. Both steps read the one minibatch: the policy
gradient is an expectation over the memory's states too, and the same weights undo the
same bias there.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from ddpg.agents import losses, networks, noise, prioritized, replay
from ddpg.agents.agent import Agent, keep_only, learn_from_replay, learning_starts
from ddpg.agents.config import DDPGConfig
from ddpg.agents.networks import Network, copy_tree, soft_update


class DDPGState(NamedTuple):
    actor: Network
    critic: Network
    actor_target: Network
    critic_target: Network
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    replay: replay.Replay  # or prioritized.PrioritizedReplay
    noise: jax.Array   # the OU process M_t, (action_size,)
    rng: jax.Array
    step: jax.Array    # transitions stored so far, int32


def make_ddpg(config: DDPGConfig, observation_size: int, action_size: int = 1) -> Agent:
    actor_net = networks.make_actor(config.actor_hidden, action_size, config.batch_norm,
                                    config.actor_final_init)
    # The same parameters, the final pre-activation z instead of tanh(z). Built only where
    # the saturation penalty needs z: with weight 0 the jitted update is the thesis's, op
    # for op.
    penalised = config.actor_saturation_penalty > 0
    actor_pre = networks.make_actor(config.actor_hidden, action_size, config.batch_norm,
                                    config.actor_final_init, squash=False) if penalised else None
    critic_net = networks.make_critic(config.critic_hidden, config.batch_norm,
                                      config.critic_final_init, config.critic_action_layer,
                                      activation=config.critic_activation)
    actor_opt = optax.adam(config.actor_learning_rate)
    critic_opt = optax.adam(config.critic_learning_rate)
    example_obs = jnp.zeros((observation_size,), jnp.float32)
    example_action = jnp.zeros((action_size,), jnp.float32)

    def init(key) -> DDPGState:
        k_actor, k_critic, k_rest = jax.random.split(key, 3)
        # is_training=True so that Haiku creates the batch-norm state, which
        # fresh_batch_norm_state then sets to TensorFlow's start (mean 0, variance 1).
        a_params, a_state = actor_net.init(k_actor, example_obs[None], True)
        c_params, c_state = critic_net.init(k_critic, example_obs[None], example_action[None], True)
        actor = Network(a_params, networks.fresh_batch_norm_state(a_state))
        critic = Network(c_params, networks.fresh_batch_norm_state(c_state))
        example = replay.Transition(example_obs, example_action, jnp.zeros((), jnp.float32),
                                    example_obs, jnp.zeros((), jnp.bool_))
        return DDPGState(
            # Targets start as copies (theta' <- theta), in buffers of their own.
            actor=actor, critic=critic, actor_target=copy_tree(actor), critic_target=copy_tree(critic),
            actor_opt=actor_opt.init(a_params), critic_opt=critic_opt.init(c_params),
            replay=init_memory(config, example),
            noise=jnp.zeros((action_size,), jnp.float32), rng=k_rest,
            step=jnp.zeros((), jnp.int32))

    def policy(network: Network, obs):
        action, _ = actor_net.apply(network.params, network.state, obs[None], False)
        return action[0]

    def greedy(state: DDPGState, obs):
        return policy(state.actor, obs)

    def targets(state: DDPGState, batch: replay.Transition):
        """Line 9: y_j from the target networks, in inference mode."""
        next_action, _ = actor_net.apply(state.actor_target.params, state.actor_target.state,
                                         batch.next_obs, False)
        q_t, _ = critic_net.apply(state.critic_target.params, state.critic_target.state,
                                  batch.next_obs, next_action, False)
        # With the default time_limit "terminal" (the author's code), gamma is 0 at the time
        # limit, so y = r there; "bootstrap" keeps r + gamma Q', as most DDPG code does.
        gamma = losses.discounts(config.discount, batch.done, config.time_limit)
        return losses.td_target(batch.reward, gamma, q_t)

    def weighted_update(state: DDPGState, batch: replay.Transition, weights=None):
        """`update` with each transition's importance weight (None: all equal, the thesis),
        also returning the TD errors y - Q(s, a) before the step (the new priorities)."""
        y = targets(state, batch)

        # Line 10: gradient descent on the mean squared TD error (+ L2 weight decay).
        def critic_loss(params):
            q_tm1, bn_state = critic_net.apply(params, state.critic.state, batch.obs,
                                               batch.action, True)
            loss = losses.mean_squared_td_error(q_tm1, y, weights)
            # L2 on every critic parameter, biases (and batch norm's scale and offset) too:
            # 0.5 c sum p^2, as the author's tf.nn.l2_loss.
            return loss + losses.l2_penalty(params, config.critic_weight_decay), (loss, q_tm1, bn_state)

        grads, (td_loss, q_tm1, c_bn) = jax.grad(critic_loss, has_aux=True)(state.critic.params)
        updates, c_opt = critic_opt.update(grads, state.critic_opt, state.critic.params)
        critic = Network(optax.apply_updates(state.critic.params, updates), c_bn)

        # Line 11: gradient ascent on Q(s, pi(s)) with respect to the actor.
        def actor_loss(params):
            if penalised:
                z, bn_state = actor_pre.apply(params, state.actor.state, batch.obs, True)
                a = jnp.tanh(z)
            else:
                a, bn_state = actor_net.apply(params, state.actor.state, batch.obs, True)
            # The critic in training mode, as in its own step; the batch-norm
            # statistics of this pass (of pi's actions, not replayed ones) are dropped. With
            # canonical batch norm, each Q_j then depends on the whole batch's actions.
            q, _ = critic_net.apply(critic.params, critic.state, batch.obs, a, True)
            loss = losses.deterministic_policy_loss(q, weights)
            total = loss + losses.l2_penalty(params, config.actor_weight_decay)
            if penalised:
                total = total + losses.saturation_penalty(z, config.actor_saturation_penalty)
            return total, (loss, bn_state)

        grads, (pi_loss, a_bn) = jax.grad(actor_loss, has_aux=True)(state.actor.params)
        updates, a_opt = actor_opt.update(grads, state.actor_opt, state.actor.params)
        actor = Network(optax.apply_updates(state.actor.params, updates), a_bn)

        # Lines 12-13: low-pass target networks.
        tau = config.target_update_rate
        new_state = state._replace(
            actor=actor, critic=critic, actor_opt=a_opt, critic_opt=c_opt,
            actor_target=soft_update(state.actor_target, actor, tau),
            critic_target=soft_update(state.critic_target, critic, tau))
        # The TD loss and the policy loss alone: the L2 and saturation terms are left out.
        metrics = {"critic_loss": td_loss, "actor_loss": pi_loss, "q_mean": jnp.mean(q_tm1)}
        return new_state, metrics, y - q_tm1

    return Agent(init=init, explore=make_explore(config, greedy), greedy=greedy,
                 acting=lambda s: keep_only(s, "actor"), env_action=lambda a: a,
                 end_episode=end_episode, store=make_store(config),
                 update=unweighted(weighted_update),
                 learn=make_learn(config, weighted_update), targets=targets,
                 example_action=example_action,
                 learning_starts=learning_starts(config.warmup_steps, config.batch_size))


# Lines 5 to 8, the same for every DDPG variant (`shared_phi` too): any state with the
# fields `rng`, `noise`, `step` and `replay` of `DDPGState`.

def make_explore(config: DDPGConfig, greedy):
    """Line 5: a_t = pi(s_t) + M_t, clipped to the actions' range (uniform actions through a
    warm-up of ``uniform`` policy), for the policy `greedy(state, obs)`.

    The clipped action is what the task applies and what D stores. The author's code clips
    only what the environment gets and stores pi(s) + M unclipped (the implementation
    chapter lists it): here the critic is never asked about a force the cart never felt."""
    def explore(state, obs):
        rng, k_noise, k_uniform = jax.random.split(state.rng, 3)
        if config.noise == "ou":
            m = noise.ou_step(state.noise, k_noise, config.noise_sigma, config.noise_theta,
                              config.noise_dt)
        else:
            m = state.noise
        action = jnp.clip(greedy(state, obs) + m, -1.0, 1.0)
        if config.warmup_policy == "uniform":
            uniform = jax.random.uniform(k_uniform, action.shape, action.dtype, -1.0, 1.0)
            action = jnp.where(state.step < config.warmup_steps, uniform, action)
        return action, state._replace(noise=m, rng=rng)

    return explore


def end_episode(state, done):
    """The OU process restarts at zero where an episode ended."""
    return state._replace(noise=jnp.where(done, jnp.zeros_like(state.noise), state.noise))


def init_memory(config: DDPGConfig, example: replay.Transition):
    """Line 1: the replay memory D, with priorities where `replay_sampling` asks."""
    memory = prioritized if config.replay_sampling == "prioritized" else replay
    return memory.init(config.memory_capacity, example)


def make_store(config: DDPGConfig):
    """Line 7: put the transition in D (at the largest priority so far, if prioritised)."""
    def store(state, transition: replay.Transition):
        if config.replay_sampling == "prioritized":
            stored = prioritized.add(state.replay, transition, config.priority_exponent)
        else:
            stored = replay.add(state.replay, transition)
        return state._replace(replay=stored, step=state.step + 1)

    return store


def unweighted(weighted_update):
    """`Agent.update` (state, batch) -> (state, metrics) from a `weighted_update`, every
    transition weighted alike and the TD errors left unread."""
    def update(state, batch):
        new_state, metrics, _ = weighted_update(state, batch)
        return new_state, metrics
    return update


def make_learn(config: DDPGConfig, weighted_update):
    """Line 8 then the update. Uniform: `agent.learn_from_replay`. Prioritised: draw by
    priority, update with the importance weights, then set the drawn transitions'
    priorities to their TD errors. `weighted_update(state, batch, weights)` returns
    (state, metrics, td_errors); weights None means all equal."""
    if config.replay_sampling != "prioritized":
        return learn_from_replay(unweighted(weighted_update), config.batch_size,
                                 config.use_replay)

    def learn(state):
        rng, key = jax.random.split(state.rng)
        correction = prioritized.beta(state.step, config.priority_correction_start,
                                      config.priority_correction_steps)
        batch, index, weights = prioritized.sample(state.replay, key, config.batch_size,
                                                   correction)
        new_state, metrics, td_error = weighted_update(state._replace(rng=rng), batch, weights)
        memory = prioritized.update_priorities(new_state.replay, index, td_error,
                                               config.priority_exponent, config.priority_epsilon)
        return new_state._replace(replay=memory), metrics

    return learn
