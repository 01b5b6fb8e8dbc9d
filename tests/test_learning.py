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


# --- the cart-pole ----------------------------------------------------------------------
# Measured here and kept as findings, not hidden: with Table 4.1's hyperparameters DDPG did
# not learn the balance task within the few minutes a test may take (60k steps, one seed,
# handcrafted reward, warm-up 5k: test return -1256 after starting at -3031). Its actor
# saturates at one rail within the first thousand updates, while the critic, behind a
# target network with tau = 1e-3 and gamma = 0.99, needs ~1/(tau (1 - gamma)) = 1e5 updates
# to propagate values over its horizon. So the cart-pole learning test uses a stock DDPG
# set-up (stable-baselines3's defaults, as in benchmarks/crosscheck_sb3_defaults.py), which
# learns dm_control's balance in ~20k steps; Table 4.1 itself is exercised by the bandit
# test above and, at full length, by the experiments of the book.

def _test_returns(config, task, steps, seeds, eval_every):
    from ddpg.run_config import RunConfig
    from ddpg.train import train

    run = RunConfig(total_steps=steps, seeds=seeds, eval_every=eval_every, eval_episodes=2)
    return train(config, task, run, show_progress=False).test_returns.mean(-1)  # (S, E)


def test_ddpg_learns_to_balance_the_cart_pole():
    import sys
    from pathlib import Path

    from tasks.config import TaskConfig

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    from crosscheck_sb3_defaults import SB3_DEFAULTS

    task = TaskConfig(reward="swingup", observation="dm_control", start="balance",
                      episode_length=1000)
    returns = _test_returns(SB3_DEFAULTS, task, 20_000, (0,), 2000)[0]
    # dm_control's balance scores at most 1000; the initial policy drops the pole.
    assert returns[-1] > 600 and returns[-1] > returns[0] + 300, returns


def test_dqn_learns_to_balance_the_cart_pole():
    """DQN at its defaults (Table 4.1 where it applies), warm-up shortened to 1k steps."""
    from tasks.config import TaskConfig

    task = TaskConfig(reward="handcrafted", start="balance", episode_length=500)
    returns = _test_returns(DQNConfig(warmup_steps=1000), task, 40_000, (0, 1), 2500)
    # Holding the pole for the 5 s scores about 245; dropping it, below -400. Epsilon is
    # still ~0.65 at the end, and the greedy policy swings between the two, so the test
    # asks that each trial finds a balancing policy, not that it keeps it.
    assert (returns[:, 0] < -400).all(), returns
    assert (returns.max(axis=1) > 200).all(), returns
