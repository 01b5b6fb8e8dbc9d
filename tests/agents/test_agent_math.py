"""Agent math against hand computations: targets, soft updates, replay, noise, networks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ddpg.agents import losses, networks, noise, replay
from ddpg.agents.config import DDPGConfig, DQNConfig
from ddpg.agents.ddpg import make_ddpg
from ddpg.agents.dqn import action_values, epsilon, make_dqn
from ddpg.agents.networks import Network, soft_update

SMALL = dict(actor_hidden=(8, 6), critic_hidden=(8, 6), batch_size=4, replay_capacity=64,
             warmup_steps=0)


def _batch(n, obs_size=4, seed=0, done=None):
    rng = np.random.default_rng(seed)
    return replay.Transition(
        obs=jnp.asarray(rng.normal(size=(n, obs_size)), jnp.float32),
        action=jnp.asarray(rng.uniform(-1, 1, (n, 1)), jnp.float32),
        reward=jnp.asarray(rng.normal(size=(n,)), jnp.float32),
        next_obs=jnp.asarray(rng.normal(size=(n, obs_size)), jnp.float32),
        done=jnp.zeros(n, bool) if done is None else jnp.asarray(done, bool))


@pytest.mark.parametrize("jit", [False, True])
def test_td_target_by_hand(jit):
    fn = jax.jit(losses.td_target) if jit else losses.td_target
    y = fn(jnp.array([1.0, 2.0]), 0.9, jnp.array([10.0, -1.0]))
    np.testing.assert_allclose(y, [10.0, 1.1], rtol=1e-6)


@pytest.mark.parametrize("jit", [False, True])
def test_dqn_target_by_hand(jit):
    fn = jax.jit(losses.dqn_target) if jit else losses.dqn_target
    y = fn(jnp.array([0.0, 1.0]), 0.5, jnp.array([[1.0, 3.0, 2.0], [0.0, -1.0, -2.0]]))
    np.testing.assert_allclose(y, [1.5, 1.0])


def test_losses_by_hand():
    assert float(losses.mean_squared_td_error(jnp.array([1.0, 2.0]), jnp.array([0.0, 4.0]))) == 2.5
    assert float(losses.deterministic_policy_loss(jnp.array([1.0, 3.0]))) == -2.0
    params = {"w": jnp.array([1.0, 2.0]), "b": jnp.array([3.0])}
    assert float(losses.l2_penalty(params, 0.1)) == pytest.approx(0.5 * 0.1 * 14.0)


def test_soft_update_by_hand_and_tau_one_copies():
    target = Network({"l": {"w": jnp.array([0.0, 10.0])}}, {})
    online = Network({"l": {"w": jnp.array([1.0, 0.0])}}, {})
    mixed = soft_update(target, online, 0.1)
    np.testing.assert_allclose(mixed.params["l"]["w"], [0.1, 9.0], rtol=1e-6)
    copied = soft_update(target, online, 1.0)
    np.testing.assert_array_equal(copied.params["l"]["w"], online.params["l"]["w"])


def _ddpg_state_with_memory(config, n=40, obs_size=4):
    agent = make_ddpg(config, obs_size)
    state = agent.init(jax.random.PRNGKey(0))
    data = _batch(n, obs_size, seed=1)
    for i in range(n):
        state = agent.store(state, jax.tree_util.tree_map(lambda x: x[i], data))
    return agent, state, data


@pytest.mark.parametrize("tau", [1.0, 0.25])
def test_ddpg_update_uses_the_thesis_targets_and_soft_updates(tau):
    config = DDPGConfig(**{**SMALL, "target_update_rate": tau, "critic_weight_decay": 0.0})
    agent, state, _ = _ddpg_state_with_memory(config)
    # Make the targets differ from the online networks, so that using the wrong one shows.
    state = state._replace(actor_target=jax.tree_util.tree_map(lambda x: x * 1.5, state.actor_target),
                           critic_target=jax.tree_util.tree_map(lambda x: x - 0.1, state.critic_target))
    batch = _batch(4, seed=7)
    actor_net = networks.make_actor(config.actor_hidden)
    critic_net = networks.make_critic(config.critic_hidden)
    a_next, _ = actor_net.apply(state.actor_target.params, {}, batch.next_obs, False)
    q_next, _ = critic_net.apply(state.critic_target.params, {}, batch.next_obs, a_next, False)
    y = batch.reward + 0.99 * q_next
    q, _ = critic_net.apply(state.critic.params, {}, batch.obs, batch.action, False)
    expected_loss = np.mean((np.asarray(y) - np.asarray(q)) ** 2)

    new, metrics = jax.jit(agent.update)(state, batch)
    assert float(metrics["critic_loss"]) == pytest.approx(expected_loss, rel=1e-5)
    expect_target = jax.tree_util.tree_map(lambda t, o: tau * o + (1 - tau) * t,
                                           state.critic_target.params, new.critic.params)
    for got, want in zip(jax.tree_util.tree_leaves(new.critic_target.params),
                         jax.tree_util.tree_leaves(expect_target)):
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
    if tau == 1.0:  # no target network: the targets are exact copies
        for got, want in zip(jax.tree_util.tree_leaves(new.actor_target.params),
                             jax.tree_util.tree_leaves(new.actor.params)):
            np.testing.assert_array_equal(got, want)


def test_actor_step_follows_the_critics_action_gradient():
    """One actor step with plain SGD direction: d(-Q)/dxi has the sign of -dQ/da da/dxi."""
    config = DDPGConfig(**SMALL, critic_weight_decay=0.0)
    agent, state, _ = _ddpg_state_with_memory(config)
    batch = _batch(4, seed=3)
    new, _ = agent.update(state, batch)
    critic_net = networks.make_critic(config.critic_hidden)
    actor_net = networks.make_actor(config.actor_hidden)

    def mean_q(actor_params):
        a, _ = actor_net.apply(actor_params, {}, batch.obs, False)
        return jnp.mean(critic_net.apply(new.critic.params, {}, batch.obs, a, False)[0])

    # The actor step ascends Q under the updated critic (Algorithm 2, line 11).
    assert float(mean_q(new.actor.params)) > float(mean_q(state.actor.params))


def test_saturation_penalty_by_hand():
    z = jnp.array([[0.5, 4.0], [-5.0, 3.0]])
    # Excess beyond the margin 3: [[0, 1], [2, 0]]; per row 1 and 4; mean 2.5; weight 2.
    assert float(losses.saturation_penalty(z, 2.0)) == pytest.approx(5.0)
    assert float(losses.saturation_penalty(z, 2.0, margin=5.0)) == 0.0
    assert losses.SATURATION_MARGIN == 3.0 and float(jnp.tanh(3.0)) == pytest.approx(0.995, abs=1e-3)


@pytest.mark.parametrize("penalty", [0.0, 1.0])
def test_saturated_actor_gets_no_gradient_unless_its_saturation_is_penalised(penalty):
    """An actor whose tanh sits at exactly 1.0 in float32 gets an exact zero gradient from
    any critic: Adam then leaves its final layer where it is. The saturation penalty pulls
    the pre-activation back towards the tanh's working range."""
    config = DDPGConfig(**SMALL, critic_weight_decay=0.0, actor_saturation_penalty=penalty)
    agent, state, _ = _ddpg_state_with_memory(config)
    params = dict(state.actor.params)
    params["action"] = {**params["action"], "b": jnp.full_like(params["action"]["b"], 30.0)}
    state = state._replace(actor=state.actor._replace(params=params))
    batch = _batch(4, seed=3)
    assert np.all(np.asarray(agent.greedy(state, batch.obs[0])) == 1.0)
    new, _ = agent.update(state, batch)
    before, after = params["action"], new.actor.params["action"]
    if penalty == 0.0:
        np.testing.assert_array_equal(after["b"], before["b"])
        np.testing.assert_array_equal(after["w"], before["w"])
    else:
        assert float(after["b"][0]) < float(before["b"][0])


def test_replay_ring_buffer_and_uniform_sampling():
    example = replay.Transition(jnp.zeros(2), jnp.zeros(1), jnp.zeros(()), jnp.zeros(2),
                                jnp.zeros((), bool))
    buf = replay.init(5, example)
    for i in range(7):
        buf = replay.add(buf, replay.Transition(jnp.full(2, i), jnp.full(1, i), jnp.float32(i),
                                                jnp.full(2, i + 1), jnp.bool_(i % 3 == 2)))
    assert int(buf.size) == 5 and int(buf.position) == 2
    np.testing.assert_array_equal(buf.data.reward, [5, 6, 2, 3, 4])  # 0 and 1 overwritten
    np.testing.assert_array_equal(buf.data.done, [True, False, True, False, False])
    np.testing.assert_array_equal(replay.latest(buf, 3).reward, [4, 5, 6])
    sample = replay.sample(buf, jax.random.PRNGKey(0), 10_000)
    counts = np.bincount(np.asarray(sample.reward, int), minlength=7)
    assert counts[0] == counts[1] == 0
    assert counts[2:].min() > 1800  # uniform over the 5 stored: 2000 each
    # Partially filled: only stored transitions are drawn.
    part = replay.add(replay.init(5, example), replay.Transition(
        jnp.ones(2), jnp.ones(1), jnp.float32(9), jnp.ones(2), jnp.bool_(False)))
    assert set(np.asarray(replay.sample(part, jax.random.PRNGKey(1), 100).reward)) == {9.0}


def test_no_replay_trains_on_exactly_the_last_batch():
    config = DDPGConfig(**{**SMALL, "use_replay": False, "batch_size": 32, "replay_capacity": 64})
    assert config.memory_capacity == 32
    agent, state, data = _ddpg_state_with_memory(config, n=40)
    batch = replay.latest(state.replay, 32)
    np.testing.assert_array_equal(batch.reward, data.reward[8:40])
    np.testing.assert_array_equal(batch.obs, data.obs[8:40])
    learned, _ = agent.learn(state)
    direct, _ = agent.update(state, replay.Transition(*[x[8:40] for x in data]))
    for a, b in zip(jax.tree_util.tree_leaves(learned.actor), jax.tree_util.tree_leaves(direct.actor)):
        np.testing.assert_array_equal(a, b)


def _ou_path(sigma, theta, dt, chains, steps):
    """`steps` values of `chains` independent OU processes started stationary."""
    var = noise.ou_stationary_variance(sigma, theta, dt)
    start = jnp.sqrt(var) * jax.random.normal(jax.random.PRNGKey(0), (chains,))

    def body(m, key):
        m = noise.ou_step(m, key, sigma, theta, dt)
        return m, m

    return np.asarray(jax.lax.scan(body, start, jax.random.split(jax.random.PRNGKey(1), steps))[1])


def test_default_noise_is_the_authors_once_per_control_step():
    """The author's M <- M - theta M + N(0, sigma): variance sigma^2 / (2 theta - theta^2)
    = 0.144 and lag-one autocorrelation 1 - theta = 0.85, at the config's defaults."""
    c = DDPGConfig()
    var = noise.ou_stationary_variance(c.noise_sigma, c.noise_theta, c.noise_dt)
    assert var == pytest.approx(0.2**2 / (2 * 0.15 - 0.15**2), rel=1e-12)
    assert var == pytest.approx(0.144, abs=5e-4)
    path = _ou_path(c.noise_sigma, c.noise_theta, c.noise_dt, chains=64, steps=5_000)
    # ~64 x 5000 / 12 independent samples (correlation time ~6 steps): ~1% error.
    assert float(np.var(path)) == pytest.approx(0.144, rel=0.03)
    lag_one = np.corrcoef(path[:-1].ravel(), path[1:].ravel())[0, 1]
    assert lag_one == pytest.approx(0.85, abs=0.01)
    # The same process written as the author's recursion, with the same draws.
    m, key = jnp.zeros(1), jax.random.PRNGKey(3)
    ours = noise.ou_step(m + 0.5, key, c.noise_sigma, c.noise_theta, c.noise_dt)
    authors = (m + 0.5) - c.noise_theta * (m + 0.5) + c.noise_sigma * jax.random.normal(key, (1,))
    np.testing.assert_allclose(ours, authors, rtol=1e-6)


def test_ou_memory_is_where_the_autocorrelation_falls_to_one_over_e():
    for dt in (1.0, 0.01):
        n = noise.ou_memory_steps(0.15, dt)
        assert (1 - 0.15 * dt) ** n == pytest.approx(np.exp(-1.0), rel=1e-12)
    # The author's step forgets within a handful of steps; the 0.01 reading within hundreds.
    assert 6 < noise.ou_memory_steps(0.15, 1.0) < 7 < 600 < noise.ou_memory_steps(0.15, 0.01)


def test_ou_noise_at_dt_001_has_the_continuous_time_variance():
    """The stable-baselines3 reading (dt = 0.01): variance 0.133, memory ~670 steps."""
    sigma, theta, dt = 0.2, 0.15, 0.01
    var = noise.ou_stationary_variance(sigma, theta, dt)
    assert var == pytest.approx(0.1334, abs=5e-4)  # "the overall noise variance is 0.13"
    chains, steps = 256, 20_000
    start = jnp.sqrt(var) * jax.random.normal(jax.random.PRNGKey(0), (chains,))

    def body(m, key):
        m = noise.ou_step(m, key, sigma, theta, dt)
        return m, m

    _, path = jax.lax.scan(body, start, jax.random.split(jax.random.PRNGKey(1), steps))
    # ~3,800 independent samples (correlation time 1/(theta dt) = 667 steps): ~2.3% error.
    assert float(jnp.var(path)) == pytest.approx(var, rel=0.1)
    lag = 667
    corr = np.corrcoef(np.asarray(path[:-lag]).ravel(), np.asarray(path[lag:]).ravel())[0, 1]
    assert corr == pytest.approx(np.exp(-1), abs=0.08)


def test_final_layers_are_drawn_within_their_bounds():
    """Policy U(+-3e-3), critic U(+-3e-4) by default (the author's code), each its own field."""
    for config in (DDPGConfig(), DDPGConfig(actor_final_init=0.05, critic_final_init=0.01)):
        state = make_ddpg(config, 4).init(jax.random.PRNGKey(0))
        for layer, bound in ((state.actor.params["action"], config.actor_final_init),
                             (state.critic.params["q"], config.critic_final_init)):
            values = np.concatenate([np.ravel(layer["w"]), np.ravel(layer["b"])])
            assert np.max(np.abs(values)) <= bound
            assert np.max(np.abs(values)) > 0.9 * bound  # drawn over the whole range
        hidden = np.abs(np.asarray(state.critic.params["hidden_1"]["w"]))
        assert hidden.max() > 2 * config.critic_final_init  # the bound is the last layer's only


@pytest.mark.parametrize("make_agent, config_class", [(lambda c: make_ddpg(c, 4), DDPGConfig),
                                                      (lambda c: make_dqn(c, 4), DQNConfig)])
def test_td_target_is_the_reward_on_an_episodes_last_step_when_terminal(make_agent, config_class):
    small = (dict(SMALL) if config_class is DDPGConfig else
             dict(hidden=(8, 6), batch_size=4, replay_capacity=64, warmup_steps=0))
    done = [True, False, True, False]
    batch = _batch(4, seed=9, done=done)
    if config_class is DQNConfig:  # DQN stores action indices
        batch = batch._replace(action=jnp.array([0, 1, 2, 3], jnp.int32))
    terminal_agent = make_agent(config_class(**small, time_limit="terminal"))
    bootstrap_agent = make_agent(config_class(**small, time_limit="bootstrap"))
    state = terminal_agent.init(jax.random.PRNGKey(0))
    y_terminal = np.asarray(jax.jit(terminal_agent.targets)(state, batch))
    y_bootstrap = np.asarray(jax.jit(bootstrap_agent.targets)(state, batch))
    reward = np.asarray(batch.reward)
    # On the last step the author's target is y = r; with bootstrapping it is r + gamma Q'.
    np.testing.assert_array_equal(y_terminal[[0, 2]], reward[[0, 2]])
    assert np.all(np.abs(y_bootstrap[[0, 2]] - reward[[0, 2]]) > 0)
    # Elsewhere both bootstrap, identically.
    np.testing.assert_array_equal(y_terminal[[1, 3]], y_bootstrap[[1, 3]])
    assert np.all(np.abs(y_terminal[[1, 3]] - reward[[1, 3]]) > 0)
    # And the update regresses on these targets: its TD loss follows the switch.
    terminal_loss = float(terminal_agent.update(state, batch)[1]["critic_loss"])
    bootstrap_loss = float(bootstrap_agent.update(state, batch)[1]["critic_loss"])
    assert terminal_loss != bootstrap_loss


def test_exploration_noise_restarts_each_episode():
    agent = make_ddpg(DDPGConfig(**SMALL), 4)
    state = agent.init(jax.random.PRNGKey(0))
    for _ in range(5):
        _, state = agent.explore(state, jnp.zeros(4))
    assert float(jnp.abs(state.noise).sum()) > 0
    assert float(jnp.abs(agent.end_episode(state, jnp.bool_(False)).noise).sum()) > 0
    np.testing.assert_array_equal(agent.end_episode(state, jnp.bool_(True)).noise, 0.0)


def test_table_4_1_networks_have_about_123k_parameters():
    agent = make_ddpg(DDPGConfig(), 4)
    state = agent.init(jax.random.PRNGKey(0))
    # Actor 4-400-300-1; critic 4-400, (400+1)-300, 300-1: weights plus biases.
    assert networks.count_parameters(state.actor.params) == (4 * 400 + 400) + (400 * 300 + 300) + 301
    assert networks.count_parameters(state.critic.params) == (4 * 400 + 400) + (401 * 300 + 300) + 301
    assert networks.count_parameters(state.actor.params) == 122_601
    assert networks.count_parameters(state.critic.params) == 122_901


def test_initialisation_follows_the_ddpg_paper():
    actor = networks.make_actor((400, 300))
    params, _ = actor.init(jax.random.PRNGKey(0), jnp.zeros((1, 4)), True)
    assert float(jnp.abs(params["action"]["w"]).max()) <= 3e-3
    assert float(jnp.abs(params["hidden_1"]["w"]).max()) <= 1 / np.sqrt(400)
    assert float(jnp.abs(params["hidden_1"]["w"]).max()) > 0.9 / np.sqrt(400)
    # Biases too use the layer's fan-in: the first layer's is the state size, 4.
    assert 0.9 * 0.5 < float(jnp.abs(params["hidden_0"]["b"]).max()) <= 0.5


@pytest.mark.parametrize("mode", ["canonical", "ddpg_paper"])
def test_batch_norm_uses_batch_statistics_in_training_and_running_ones_in_eval(mode):
    actor = networks.make_actor((8, 6), batch_norm=mode)
    x = jax.random.normal(jax.random.PRNGKey(1), (16, 4)) * 3 + 1
    params, bn = actor.init(jax.random.PRNGKey(0), x, True)
    y_train, new_bn = actor.apply(params, bn, x, True)
    y_other, _ = actor.apply(params, bn, x.at[1:].multiply(5.0), True)
    # Training mode: row 0's output depends on the other rows (batch statistics).
    assert not np.allclose(y_train[0], y_other[0])
    # ... and the running statistics move.
    assert any(not np.allclose(a, b) for a, b in zip(jax.tree_util.tree_leaves(bn),
                                                   jax.tree_util.tree_leaves(new_bn)))
    # Eval mode: each row alone, and the state is unchanged.
    y_eval, same_bn = actor.apply(params, new_bn, x, False)
    y_eval_other, _ = actor.apply(params, new_bn, x.at[1:].multiply(5.0), False)
    np.testing.assert_allclose(y_eval[0], y_eval_other[0], rtol=1e-6)
    for a, b in zip(jax.tree_util.tree_leaves(new_bn), jax.tree_util.tree_leaves(same_bn)):
        np.testing.assert_array_equal(a, b)
    names = set(params)
    assert ("actor/~/bn_input" in names or "bn_input" in names) == (mode == "ddpg_paper")


@pytest.mark.parametrize("mode", ["canonical", "ddpg_paper"])
def test_initial_batch_norm_policy_acts_like_the_plain_one(mode):
    """Before any update, inference-mode batch norm (mean 0, variance 1, as TensorFlow
    starts it) is the identity up to eps, so the warm-up acts as without batch norm.
    Haiku's init alone would leave the example batch's variance, 0, there."""
    obs = jax.random.normal(jax.random.PRNGKey(2), (5, 4))
    agent_bn = make_ddpg(DDPGConfig(batch_norm=mode), 4)
    agent_plain = make_ddpg(DDPGConfig(), 4)
    state_bn = agent_bn.init(jax.random.PRNGKey(0))
    plain = agent_plain.init(jax.random.PRNGKey(0))
    # The same layer weights (the batch norm modules only add scale and offset).
    plain_params = {k: v for k, v in state_bn.actor.params.items() if "bn" not in k}
    state = plain._replace(actor=plain.actor._replace(params=plain_params))
    eps = 1e-3  # hk.BatchNorm's eps in ddpg.agents.networks
    with_bn = jax.vmap(lambda o: agent_bn.greedy(state_bn, o))(obs)
    without = jax.vmap(lambda o: agent_plain.greedy(state, o))(obs)
    layers = 3 if mode == "ddpg_paper" else 2
    np.testing.assert_allclose(with_bn, without, rtol=layers * eps, atol=1e-6)
    assert float(jnp.abs(with_bn).max()) < 0.1  # a near-zero initial policy, not a rail


def test_batch_norm_placement_in_the_critic():
    def bn_modules(mode):
        critic = networks.make_critic((8, 6), batch_norm=mode)
        params, _ = critic.init(jax.random.PRNGKey(0), jnp.ones((3, 4)), jnp.ones((3, 1)), True)
        return sorted(k for k in params if "bn" in k)

    assert bn_modules("off") == []
    assert bn_modules("canonical") == ["bn_0", "bn_1"]
    assert bn_modules("ddpg_paper") == ["bn_0", "bn_input"]  # only before the action enters


@pytest.mark.parametrize("mode", ["off", "canonical", "ddpg_paper"])
def test_learning_keeps_the_state_layout(mode):
    """The training loop branches between learning and not: both must give one layout."""
    config = DDPGConfig(**SMALL, batch_norm=mode)
    agent, state, _ = _ddpg_state_with_memory(config)
    new, metrics = jax.jit(agent.learn)(state)
    assert np.isfinite(float(metrics["critic_loss"]))
    layout = lambda tree: jax.tree_util.tree_map(lambda x: (x.shape, x.dtype), tree)
    assert layout(new) == layout(state)
    if mode != "off":
        assert new.critic.state != {} and new.actor.state != {}


def test_dqn_update_targets_and_epsilon():
    config = DQNConfig(hidden=(8,), batch_size=4, replay_capacity=16, warmup_steps=0,
                       num_actions=3, target_update_rate=1.0)
    agent = make_dqn(config, 4)
    state = agent.init(jax.random.PRNGKey(0))
    state = state._replace(q_target=jax.tree_util.tree_map(lambda x: x + 0.05, state.q_target))
    data = _batch(4)
    batch = data._replace(action=jnp.array([0, 2, 1, 2], jnp.int32))
    q_net = networks.make_q_network((8,), 3)
    q_next, _ = q_net.apply(state.q_target.params, {}, batch.next_obs, False)
    y = batch.reward + 0.99 * q_next.max(-1)
    q_all, _ = q_net.apply(state.q.params, {}, batch.obs, False)
    q = q_all[jnp.arange(4), batch.action]
    new, metrics = agent.update(state, batch)
    assert float(metrics["critic_loss"]) == pytest.approx(float(jnp.mean((y - q) ** 2)), rel=1e-5)
    for a, b in zip(jax.tree_util.tree_leaves(new.q_target), jax.tree_util.tree_leaves(new.q)):
        np.testing.assert_array_equal(a, b)  # tau = 1 copies
    np.testing.assert_allclose(action_values(config), [-1.0, 0.0, 1.0])
    assert agent.env_action(jnp.int32(2)).tolist() == [1.0]
    assert float(epsilon(config, 0)) == 1.0
    assert float(epsilon(config, config.epsilon_decay_steps // 2)) == pytest.approx(0.55)
    assert float(epsilon(config, 10 * config.epsilon_decay_steps)) == pytest.approx(0.1)


def test_dqn_acts_greedily_without_exploration():
    config = DQNConfig(hidden=(8,), epsilon_start=0.0, epsilon_end=0.0, replay_capacity=64)
    agent = make_dqn(config, 4)
    state = agent.init(jax.random.PRNGKey(0))
    obs = jnp.array([0.1, 0.2, 0.3, 0.4])
    for _ in range(5):
        a, state = agent.explore(state, obs)
        assert int(a) == int(agent.greedy(state, obs))
