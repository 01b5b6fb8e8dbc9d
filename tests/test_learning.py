"""Learning is tested, not assumed: tiny tasks that the agents must actually learn."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ddpg.config import DDPGConfig, DQNConfig
from ddpg.ddpg_agent import make_ddpg
from ddpg.dqn_agent import make_dqn
from ddpg.replay import Transition


def _contextual_bandit_batches(n_batches, batch, seed, discrete_actions=None):
    """One-step task: reward -(a - 0.5 tanh(s0))^2, so the best action depends on the state."""
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n_batches, batch, 4)).astype(np.float32)
    if discrete_actions is None:
        actions = rng.uniform(-1, 1, (n_batches, batch, 1)).astype(np.float32)
        values = actions[..., 0]
    else:
        actions = rng.integers(0, len(discrete_actions), (n_batches, batch)).astype(np.int32)
        values = np.asarray(discrete_actions)[actions]
    rewards = -((values - 0.5 * np.tanh(obs[..., 0])) ** 2).astype(np.float32)
    return Transition(jnp.asarray(obs), jnp.asarray(actions), jnp.asarray(rewards), jnp.asarray(obs))


def _train_on(agent, state, batches):
    def body(s, batch):
        s, metrics = agent.update(s, batch)
        return s, metrics["critic_loss"]

    return jax.jit(lambda s, b: jax.lax.scan(body, s, b))(state, batches)


def test_ddpg_actor_learns_the_best_action_of_a_contextual_bandit():
    """The actor must follow the critic's action gradient to a state-dependent optimum.
    Table 4.1's hyperparameters, but for the discount: the task has no future."""
    config = DDPGConfig(discount=0.0, replay_capacity=64, warmup_steps=0)
    agent = make_ddpg(config, 4)
    state = agent.init(jax.random.PRNGKey(0))
    state, losses = _train_on(agent, state, _contextual_bandit_batches(5000, 32, seed=0))
    test = jnp.asarray(np.random.default_rng(1).normal(size=(200, 4)), jnp.float32)
    actions = jax.vmap(lambda o: agent.greedy(state, o))(test)[:, 0]
    error = float(jnp.mean(jnp.abs(actions - 0.5 * jnp.tanh(test[:, 0]))))
    assert error < 0.08, error  # the untrained policy (a = 0) is off by about 0.2
    assert float(losses[-100:].mean()) < 0.1 * float(losses[:100].mean())


def test_dqn_learns_the_best_discrete_action_of_a_contextual_bandit():
    config = DQNConfig(batch_size=64, discount=0.0, replay_capacity=64, warmup_steps=0,
                       num_actions=5)
    agent = make_dqn(config, 4)
    values = np.linspace(-1, 1, 5)
    state = agent.init(jax.random.PRNGKey(0))
    state, _ = _train_on(agent, state, _contextual_bandit_batches(3000, 64, seed=0,
                                                                  discrete_actions=values))
    test = np.random.default_rng(1).normal(size=(200, 4)).astype(np.float32)
    chosen = np.asarray(jax.vmap(lambda o: agent.greedy(state, o))(jnp.asarray(test)))
    best = np.argmin(np.abs(values[None] - 0.5 * np.tanh(test[:, :1])), axis=1)
    assert np.mean(chosen == best) > 0.9
