"""Learning is tested, not assumed: tiny tasks that the agents must actually learn."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ddpg.agents.config import DDPGConfig, DQNConfig
from ddpg.agents.ddpg import make_ddpg
from ddpg.agents.dqn import make_dqn
from ddpg.agents.replay import Transition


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
    return Transition(jnp.asarray(obs), jnp.asarray(actions), jnp.asarray(rewards), jnp.asarray(obs),
                      jnp.zeros(rewards.shape, bool))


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
# not learn the balance task within the few minutes a test may take (one seed, 60k steps,
# handcrafted reward, warm-up 5k). Its actor saturates at one rail within the first
# thousand updates, while the critic, behind a target network with tau = 1e-3 and
# gamma = 0.99, needs of the order of 1/(tau (1 - gamma)) updates to propagate values over
# its horizon. A stock DDPG set-up learns faster, but over 20k steps a single seed's
# outcome turned on details as small as the last digit of an initial weight scale, so it
# makes no reliable quick test. What checks DDPG on the cart-pole is therefore the slow
# cross-check below (3 seeds, 50k steps), whose figures are in benchmarks/RESULTS.md; the
# bandit test above checks Table 4.1's update itself.
#
# Retried with the author's defaults (noise once per step, final layers U(+-3e-3) and
# U(+-3e-4), the time limit terminal), balance start, 500-step episodes, warm-up 5k, 2 seeds
# x 40k steps (~2 minutes each here): the handcrafted reward went from about -1,090 to
# spinning (-16,600 and -700 at the end); dm_control's swing-up reward from 347 to the
# cart pinned at a rail (75 and 179); with tau 5e-3, erratic (-2,700 and -1,100); with
# stock final layers and the action at the critic's input, -250 and -1,400. Table 4.1
# still does not learn an easy task within minutes. The bridge (experiments.yaml,
# `bridges`) is what names the nearest setting that does; a cart-pole learning test will
# use that setting once the bridge has run.
#
# The bridge's reverse side has named it: of Table 4.1's values undone one at a time, only
# the critic's L2 weight decay (back at 0) makes it learn dm_control's swing-up within 200k
# steps (bridge_thesis-critic_l2: 3 of 4 trials above 400, first after 70k-190k steps, a
# 50k warm-up included). On the balance task that setting still does not learn within 40k
# steps (warm-up 5k, 2 seeds, --critic-weight-decay 0): the handcrafted reward swings
# between -17,000 and 248, dm_control's swing-up reward falls from 347 to about 250. So
# no cart-pole test of Table 4.1's DDPG fits in minutes here; the nearest one is that
# bridge point itself, about 20 minutes on this CPU: the slow test below runs it.

@pytest.mark.slow
def test_table_4_1_without_the_critic_l2_learns_the_swing_up(tmp_path, monkeypatch):
    """The learning test of Table 4.1's DDPG on the cart-pole, at the nearest setting that
    learns (see the findings above): Table 4.1 with the critic's L2 weight decay at 0, on
    dm_control's swing-up, the bridge point bridge_thesis-critic_l2 in the pilot profile
    (4 trials x 200k steps, about 20 minutes here: `pytest --run-slow`). With the L2 on
    (bridge_thesis) no trial learned; without it 3 of 4 passed 400 when it was committed."""
    from ddpg.experiments import runner
    from ddpg.experiments.registry import load_registry

    monkeypatch.setenv("DDPG_RESULTS", str(tmp_path / "results"))
    experiment = load_registry().resolve("bridge_thesis-critic_l2", "pilot")
    assert experiment.agent.critic_weight_decay == 0.0 and experiment.agent.batch_size == 32
    result = runner.run_experiment(experiment, show_progress=False)
    final = result.test_returns.mean(-1)[:, -1]  # (trials,): the last evaluation's return
    # Hanging or pinned at a rail scores about 75-150; swinging up and holding, above 400
    # (the bridge's threshold in the book, `ddpg.book.bridge.LEARNED_RETURN`).
    assert (final > 400.0).sum() >= 2, final


def _test_returns(config, task, steps, seeds, eval_every):
    from ddpg.training.run_config import RunConfig
    from ddpg.training.train import train

    run = RunConfig(total_steps=steps, seeds=seeds, eval_every=eval_every, eval_episodes=2)
    return train(config, task, run, show_progress=False).test_returns.mean(-1)  # (S, E)


@pytest.mark.slow
def test_ddpg_at_stock_settings_learns_the_swing_up_like_stable_baselines3(tmp_path):
    """About 25 minutes on 2 cores: `pytest --run-slow` (or `make crosscheck`)."""
    import json
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from crosscheck_sb3_defaults import main

    assert main(["--out", str(tmp_path)]) == 0
    records = json.loads((tmp_path / "summary.json").read_text())["records"]
    at_50k = [r["test_returns"][r["eval_steps"].index(50_000)] for r in records]
    # "About as fast": most seeds well above 400 by 50k steps (a seed stuck near 74 is a
    # known failure mode of DDPG; all seeds stuck would be a defect).
    assert sum(v > 400 for v in at_50k) >= 2, at_50k


def test_dqn_learns_to_balance_the_cart_pole():
    """DQN at its defaults (Table 4.1 where it applies), the warm-up shortened to 1k steps
    and epsilon's decay to 20k (the thesis gives no DQN schedule; the default, 100k, is
    longer than this test).

    Which seeds find a balancing policy is not a property of the code alone: one CPU
    model's float rounding differs from another's, and DQN's greedy policy here jumps
    between holding and dropping the pole from one evaluation to the next. On one CPU
    model seeds 0 and 1 both balanced by 40k steps; on another only seed 1 did. Measured on
    the latter, seeds 0-9: 6 of 10 balanced by 40k, 8 of 10 by 60k (seeds 3 and 7 did not).
    So the test runs six seeds (on two cores, as long as five take) for 60k steps and asks
    that at least two balance: at the measured rate of 0.8, with seeds independent, a CPU
    model fails that about once in 600, where a DQN that cannot learn the task fails it
    every time. Every trial's best later policy must still beat its initial one."""
    from tasks.config import TaskConfig

    task = TaskConfig(reward="handcrafted", start="balance", episode_length=500)
    config = DQNConfig(warmup_steps=1000, epsilon_decay_steps=20_000)
    returns = _test_returns(config, task, 60_000, tuple(range(6)), 2500)
    # Holding the pole for the 5 s scores about 245; dropping it, below -400. Once epsilon
    # has reached its floor (step 20k on) a trial may find a balancing policy.
    assert (returns[:, 0] < -400).all(), returns
    late = returns[:, 20_000 // 2500:]
    assert (late.max(axis=1) > 200).sum() >= 2, returns
    assert (late.max(axis=1) > returns[:, 0]).all(), returns
