"""DDPG with a preprocessing network phi shared by the actor and the critic (the thesis's
future work, its section 6 and Figure 6.1), optionally with a value and a model head.

phi is the first hidden layer (`actor_hidden[0]` units, ReLU) of both networks; above it
the actor is the rest of the thesis's actor and the critic the rest of its critic (the
action enters right above phi, where the thesis's critic takes it). phi has a target copy,
low-passed with the others.

How the two gradients reach phi. Each step of Algorithm 2 keeps its own optimiser: the
critic's step (line 10) moves phi with the critic's Adam, on the TD loss (and the heads'),
and then the actor's step (line 11) moves phi with the actor's Adam, on the policy loss.
In the actor's step the gradient reaches phi only through the actor: the critic reads
phi's features with the gradient stopped, since moving the critic's own features to
raise Q would inflate the value instead of improving the policy. Two Adam states rather
than one on the summed gradient: Adam scales each step by its gradient's running size,
and the TD loss's gradients are far larger than the policy loss's, so in one shared
state the actor's share would be lost in the critic's scale.

The heads, each trained in the critic's step with its declared weight: V(s), a linear
unit on phi regressed on the same TD target y as Q (from the target networks), and
M(s, a) = s', phi and the action through one hidden layer to the next state, regressed
on the replay's s' (mean squared error over its components).
"""
from __future__ import annotations

from typing import NamedTuple

import haiku as hk
import jax
import jax.numpy as jnp
import optax

from ddpg.agents import losses, networks, replay
from ddpg.agents.agent import Agent, keep_only, learning_starts
from ddpg.agents.config import DDPGConfig
from ddpg.agents.ddpg import (end_episode, init_memory, make_explore, make_learn, make_store,
                              unweighted)
from ddpg.agents.networks import Network, copy_tree, soft_update


class SharedPhiState(NamedTuple):
    phi: Network
    actor: Network     # the actor above phi
    critic: Network    # the critic above phi, with the heads' parameters where they exist
    phi_target: Network
    actor_target: Network
    critic_target: Network
    actor_opt: optax.OptState   # over (actor, phi)
    critic_opt: optax.OptState  # over (critic, phi)
    replay: replay.Replay
    noise: jax.Array
    rng: jax.Array
    step: jax.Array


def make_phi(size: int):
    """phi(s): the first hidden layer of both networks, initialised as the thesis's are."""
    def phi(obs):
        return jax.nn.relu(networks.linear(size, "phi", obs.shape[-1])(obs))
    return hk.without_apply_rng(hk.transform(phi))


def make_heads(observation_size: int, hidden: int, final_init: float):
    """The optional heads on phi: V(phi) and M(phi, a) -> s' (one hidden layer of `hidden`)."""
    def heads(features, action):
        w_init = networks.final_init(final_init)
        value = hk.Linear(1, w_init=w_init, b_init=w_init, name="value")(features)[..., 0]
        x = jnp.concatenate([features, action], axis=-1)
        x = jax.nn.relu(networks.linear(hidden, "model_hidden", x.shape[-1])(x))
        next_obs = networks.linear(observation_size, "model", hidden)(x)
        return value, next_obs
    return hk.without_apply_rng(hk.transform(heads))


def build_shared_phi(config: DDPGConfig, observation_size: int, action_size: int = 1):
    """`SharedPhiSteps`: the agent, with its critic and actor steps."""
    size = config.actor_hidden[0]
    phi_net = make_phi(size)
    actor_net = networks.make_actor(config.actor_hidden[1:], action_size, "off",
                                    config.actor_final_init)
    critic_net = networks.make_critic(config.critic_hidden[1:], "off", config.critic_final_init,
                                      config.critic_action_layer - 1,
                                      activation=config.critic_activation)
    with_heads = config.value_head_weight > 0 or config.model_head_weight > 0
    heads_net = make_heads(observation_size, config.critic_hidden[-1], config.critic_final_init)
    actor_opt = optax.adam(config.actor_learning_rate)
    critic_opt = optax.adam(config.critic_learning_rate)
    example_obs = jnp.zeros((1, observation_size), jnp.float32)
    example_action = jnp.zeros((action_size,), jnp.float32)

    def init(key) -> SharedPhiState:
        k_phi, k_actor, k_critic, k_heads, k_rest = jax.random.split(key, 5)
        phi = Network(phi_net.init(k_phi, example_obs), {})
        features = phi_net.apply(phi.params, example_obs)
        a_params, _ = actor_net.init(k_actor, features, True)
        c_params, _ = critic_net.init(k_critic, features, example_action[None], True)
        if with_heads:
            c_params = {**c_params, **heads_net.init(k_heads, features, example_action[None])}
        actor, critic = Network(a_params, {}), Network(c_params, {})
        example = replay.Transition(example_obs[0], example_action, jnp.zeros((), jnp.float32),
                                    example_obs[0], jnp.zeros((), jnp.bool_))
        return SharedPhiState(
            phi=phi, actor=actor, critic=critic, phi_target=copy_tree(phi),
            actor_target=copy_tree(actor), critic_target=copy_tree(critic),
            actor_opt=actor_opt.init((a_params, phi.params)),
            critic_opt=critic_opt.init((c_params, phi.params)),
            replay=init_memory(config, example), noise=jnp.zeros((action_size,), jnp.float32),
            rng=k_rest, step=jnp.zeros((), jnp.int32))

    def q_head(params):
        """The critic's own parameters, without the heads' (Haiku rejects unknown modules)."""
        return {k: v for k, v in params.items() if not k.startswith(("value", "model"))}

    def act(phi_params, actor_params, obs):
        action, _ = actor_net.apply(actor_params, {}, phi_net.apply(phi_params, obs), False)
        return action

    def q_value(phi_params, critic_params, obs, action):
        q, _ = critic_net.apply(q_head(critic_params), {}, phi_net.apply(phi_params, obs),
                                action, True)
        return q

    def greedy(state: SharedPhiState, obs):
        return act(state.phi.params, state.actor.params, obs[None])[0]

    def targets(state: SharedPhiState, batch: replay.Transition):
        """Line 9: y_j from the target networks, phi' included."""
        next_action = act(state.phi_target.params, state.actor_target.params, batch.next_obs)
        q_t = q_value(state.phi_target.params, state.critic_target.params, batch.next_obs,
                      next_action)
        gamma = losses.discounts(config.discount, batch.done, config.time_limit)
        return losses.td_target(batch.reward, gamma, q_t)

    def critic_step(state: SharedPhiState, batch: replay.Transition, y, weights=None):
        """Line 10, on (critic, phi): the TD loss, the heads' losses and the critic's L2,
        with the critic's Adam. Returns (state, TD loss, Q(s, a) before the step)."""
        def critic_loss(both):
            c_params, phi_params = both
            q_tm1 = q_value(phi_params, c_params, batch.obs, batch.action)
            td = losses.mean_squared_td_error(q_tm1, y, weights)
            total = td + losses.l2_penalty(both, config.critic_weight_decay)
            if with_heads:
                # The heads' losses carry no importance weights: under prioritized replay
                # (no declared experiment combines the two) their sampling bias, and phi's
                # share of their gradients, stays uncorrected.
                heads = {k: v for k, v in c_params.items() if k.startswith(("value", "model"))}
                value, next_obs = heads_net.apply(heads, phi_net.apply(phi_params, batch.obs),
                                                  batch.action)
                total = (total + config.value_head_weight * losses.mean_squared_td_error(value, y)
                         + config.model_head_weight * jnp.mean((next_obs - batch.next_obs) ** 2))
            return total, (td, q_tm1)

        both = (state.critic.params, state.phi.params)
        grads, (td_loss, q_tm1) = jax.grad(critic_loss, has_aux=True)(both)
        updates, c_opt = critic_opt.update(grads, state.critic_opt, both)
        c_params, phi_params = optax.apply_updates(both, updates)
        return (state._replace(critic=Network(c_params, {}), phi=Network(phi_params, {}),
                               critic_opt=c_opt), td_loss, q_tm1)

    def actor_step(state: SharedPhiState, batch: replay.Transition, weights=None):
        """Line 11, on (actor, phi), with the actor's Adam: the critic (as it stands) reads
        phi's features with the gradient stopped. Returns (state, policy loss)."""
        def actor_loss(both):
            a_params, p_params = both
            features = phi_net.apply(p_params, batch.obs)
            a, _ = actor_net.apply(a_params, {}, features, True)
            q, _ = critic_net.apply(q_head(state.critic.params), {},
                                    jax.lax.stop_gradient(features), a, True)
            loss = losses.deterministic_policy_loss(q, weights)
            return loss + losses.l2_penalty(a_params, config.actor_weight_decay), loss

        both = (state.actor.params, state.phi.params)
        grads, pi_loss = jax.grad(actor_loss, has_aux=True)(both)
        updates, a_opt = actor_opt.update(grads, state.actor_opt, both)
        a_params, phi_params = optax.apply_updates(both, updates)
        return (state._replace(actor=Network(a_params, {}), phi=Network(phi_params, {}),
                               actor_opt=a_opt), pi_loss)

    def weighted_update(state: SharedPhiState, batch: replay.Transition, weights=None):
        y = targets(state, batch)
        state, td_loss, q_tm1 = critic_step(state, batch, y, weights)
        state, pi_loss = actor_step(state, batch, weights)
        # Lines 12-13, phi' with the others.
        tau = config.target_update_rate
        new_state = state._replace(
            phi_target=soft_update(state.phi_target, state.phi, tau),
            actor_target=soft_update(state.actor_target, state.actor, tau),
            critic_target=soft_update(state.critic_target, state.critic, tau))
        metrics = {"critic_loss": td_loss, "actor_loss": pi_loss, "q_mean": jnp.mean(q_tm1)}
        return new_state, metrics, y - q_tm1

    agent = Agent(init=init, explore=make_explore(config, greedy), greedy=greedy,
                  acting=lambda s: keep_only(s, "phi", "actor"), env_action=lambda a: a,
                  end_episode=end_episode, store=make_store(config),
                  update=unweighted(weighted_update),
                  learn=make_learn(config, weighted_update), targets=targets,
                  example_action=example_action,
                  learning_starts=learning_starts(config.warmup_steps, config.batch_size))
    return SharedPhiSteps(agent, critic_step, actor_step)


class SharedPhiSteps(NamedTuple):
    """The agent, and its two steps apart (to test what each does to phi)."""
    agent: Agent
    critic_step: object  # (state, batch, y, weights=None) -> (state, td_loss, q_tm1)
    actor_step: object   # (state, batch, weights=None) -> (state, pi_loss)


def make_shared_phi_ddpg(config: DDPGConfig, observation_size: int, action_size: int = 1) -> Agent:
    return build_shared_phi(config, observation_size, action_size).agent
