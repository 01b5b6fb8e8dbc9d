"""Prioritized replay (the thesis's future work): the sum tree's sums, draws in proportion
to p^alpha, the importance weights, and a learning step that rewrites the priorities of
exactly the transitions it drew; a killed run resumes bit for bit."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from ddpg.agents import networks, prioritized, replay
from ddpg.agents.config import DDPGConfig
from ddpg.agents.ddpg import make_ddpg
from ddpg.training.checkpoint import Checkpointer
from ddpg.training.mjx_loop import train_mjx
from ddpg.training.run_config import RunConfig
from tasks.cartpole_mjx import CartPoleMJX
from tasks.config import TaskConfig

EXAMPLE = replay.Transition(jnp.zeros(2), jnp.zeros(1), jnp.zeros(()), jnp.zeros(2),
                            jnp.zeros((), jnp.bool_))


def _filled(capacity, priorities, alpha):
    """A memory of `len(priorities)` transitions (obs[0] = its index) whose priorities p
    are `priorities` (set as TD errors, eps 0)."""
    memory = prioritized.init(capacity, EXAMPLE)
    for i in range(len(priorities)):
        memory = prioritized.add(memory, EXAMPLE._replace(obs=jnp.full(2, float(i))), alpha)
    index = jnp.arange(len(priorities))
    return prioritized.update_priorities(memory, index, jnp.asarray(priorities, jnp.float32),
                                         alpha, 0.0)


def _sums_hold(tree):
    tree = np.asarray(tree, np.float64)
    leaves = len(tree) // 2
    for node in range(1, leaves):
        np.testing.assert_allclose(tree[node], tree[2 * node] + tree[2 * node + 1], rtol=1e-5)


def test_every_node_is_the_sum_of_its_children_after_adds_and_updates():
    memory = prioritized.init(6, EXAMPLE)  # 8 leaves: two stay empty
    rng = np.random.default_rng(0)
    for step in range(20):  # wraps around the ring three times
        memory = prioritized.add(memory, EXAMPLE, 0.6)
        index = jnp.asarray(rng.integers(0, int(memory.memory.size), 4))  # repeats allowed
        memory = prioritized.update_priorities(memory, index, jnp.asarray(rng.normal(size=4)),
                                               0.6, 1e-6)
        _sums_hold(memory.tree)
        assert np.all(np.asarray(memory.tree[8 + 6:]) == 0)  # no leaf past the capacity
    assert memory.tree.shape == (16,) and prioritized.depth(memory) == 3


def test_a_new_transition_enters_at_the_largest_priority_so_far():
    memory = _filled(4, [0.5, 3.0, 1.0], alpha=1.0)
    memory = prioritized.add(memory, EXAMPLE, 1.0)
    np.testing.assert_allclose(np.asarray(memory.tree[4:8]), [0.5, 3.0, 1.0, 3.0])


def test_find_returns_the_leaf_whose_interval_holds_the_mass():
    memory = _filled(4, [1.0, 2.0, 3.0, 4.0], alpha=1.0)  # prefix sums 1, 3, 6, 10
    mass = jnp.asarray([0.0, 0.999, 1.0, 2.9, 3.0, 5.99, 6.0, 9.99])
    assert prioritized.find(memory.tree, mass).tolist() == [0, 0, 1, 1, 2, 2, 3, 3]


def test_the_importance_weights_are_exact_on_a_hand_built_tree():
    memory = _filled(4, [1.0, 2.0, 3.0, 4.0], alpha=1.0)
    index = jnp.asarray([0, 1, 2, 3, 3])
    # P = p / 10 and N = 4: w = (0.4 p)^-0.5, over the largest, p = 1's.
    expected = (0.4 * np.array([1, 2, 3, 4, 4])) ** -0.5 / 0.4 ** -0.5
    np.testing.assert_allclose(prioritized.importance_weights(memory, index, 0.5), expected,
                               rtol=1e-6)
    np.testing.assert_allclose(prioritized.importance_weights(memory, index, 0.0), 1.0)


def test_beta_rises_linearly_from_its_start_to_one_over_the_budget_then_stays():
    got = [float(prioritized.beta(jnp.int32(t), 0.4, 1000)) for t in (0, 500, 1000, 5000)]
    np.testing.assert_allclose(got, [0.4, 0.7, 1.0, 1.0], rtol=1e-6)


def _chi_square_p(counts, probabilities):
    return stats.chisquare(counts, counts.sum() * probabilities).pvalue


def test_draws_follow_the_priorities_and_a_uniform_sampler_fails_the_same_test():
    priorities = np.linspace(0.1, 5.0, 50)
    alpha = 0.6
    memory = _filled(64, priorities, alpha)
    batch = 32
    keys = jax.random.split(jax.random.PRNGKey(7), 100_000 // batch + 1)
    draw = jax.jit(jax.vmap(lambda k: prioritized.sample(memory, k, batch, 0.4)[1]))
    index = np.asarray(draw(keys)).ravel()[:100_000]
    counts = np.bincount(index, minlength=50)
    assert counts.size == 50  # no draw of an empty leaf
    p = priorities ** alpha / np.sum(priorities ** alpha)
    assert _chi_square_p(counts, p) > 1e-3
    # The memory's own uniform draws, put to the same test, fail it flatly.
    uniform = jax.jit(jax.vmap(lambda k: replay.sample(memory.memory, k, batch).obs[:, 0]))
    uniform_counts = np.bincount(np.asarray(uniform(keys)).astype(int).ravel()[:100_000],
                                 minlength=50)
    assert _chi_square_p(uniform_counts, p) < 1e-12
    # The drawn transitions are the indexed ones.
    transitions, drawn, _ = prioritized.sample(memory, keys[0], batch, 0.4)
    np.testing.assert_array_equal(np.asarray(transitions.obs[:, 0]), np.asarray(drawn))


TINY = dict(actor_hidden=(16, 16), critic_hidden=(16, 16), batch_size=8, replay_capacity=100,
            warmup_steps=20, replay_sampling="prioritized")


def test_a_learning_step_sets_the_priorities_of_the_transitions_it_drew_and_no_others():
    config = DDPGConfig(**TINY)
    agent = make_ddpg(config, 5)
    state = agent.init(jax.random.PRNGKey(0))
    rng = np.random.default_rng(1)
    for _ in range(30):
        state = agent.store(state, replay.Transition(
            jnp.asarray(rng.normal(size=5), jnp.float32), jnp.asarray(rng.uniform(-1, 1, 1), jnp.float32),
            jnp.float32(rng.normal()), jnp.asarray(rng.normal(size=5), jnp.float32), jnp.bool_(False)))
    before = np.asarray(state.replay.tree[128:128 + 30])
    assert np.all(before == 1.0)  # each entered at the largest priority so far, 1
    # The same draw `learn` makes, from the same split of the state's key.
    _, key = jax.random.split(state.rng)
    beta = prioritized.beta(state.step, config.priority_correction_start,
                            config.priority_correction_steps)
    batch, index, weights = prioritized.sample(state.replay, key, config.batch_size, beta)
    y = agent.targets(state, batch)
    new_state, _ = agent.learn(state)
    after = np.asarray(new_state.replay.tree[128:128 + 30])
    changed = set(np.flatnonzero(after != before).tolist())
    assert changed == set(np.asarray(index).tolist())
    assert float(new_state.replay.max_priority) >= 1.0
    _sums_hold(new_state.replay.tree)
    # Each new priority is (|y - Q(s, a)| + eps)^alpha, with the critic before the step.
    critic = networks.make_critic(config.critic_hidden, config.batch_norm,
                                  config.critic_final_init, config.critic_action_layer)
    q, _ = critic.apply(state.critic.params, state.critic.state, batch.obs, batch.action, True)
    expected = (np.abs(np.asarray(y - q)) + config.priority_epsilon) ** config.priority_exponent
    # A transition drawn twice keeps one of its (equal) priorities.
    np.testing.assert_allclose(after[np.asarray(index)], expected, rtol=1e-5)
    assert np.all(np.asarray(weights) <= 1.0) and float(np.max(weights)) == 1.0


def test_the_uniform_sampler_builds_no_tree():
    state = make_ddpg(DDPGConfig(**{**TINY, "replay_sampling": "uniform"}), 5).init(
        jax.random.PRNGKey(0))
    assert isinstance(state.replay, replay.Replay)


def test_prioritized_replay_needs_a_memory():
    with pytest.raises(ValueError, match="replay_sampling: 'prioritized' needs a memory"):
        DDPGConfig(replay_sampling="prioritized", use_replay=False)
    with pytest.raises(ValueError, match="replay_sampling.*allowed.*uniform, prioritized"):
        DDPGConfig(replay_sampling="ranked")


class _Killed(Exception):
    pass


def test_a_killed_prioritized_run_resumes_bit_identical(tmp_path):
    env = CartPoleMJX(TaskConfig(episode_length=10))
    agent = make_ddpg(DDPGConfig(**TINY), env.observation_size)
    run = RunConfig(total_steps=60, seeds=(0, 1), eval_every=10, eval_episodes=1)
    straight = train_mjx(agent, env, run)

    calls = []

    def kill_after_three_chunks(steps):
        calls.append(steps)
        if len(calls) == 3:
            raise _Killed

    checkpointer = Checkpointer(tmp_path, "prioritized", 6, interval_s=0)
    with pytest.raises(_Killed):
        train_mjx(agent, env, run, progress=kill_after_three_chunks, checkpointer=checkpointer)
    resumed = train_mjx(agent, env, run, checkpointer=Checkpointer(tmp_path, "prioritized", 6,
                                                                   interval_s=0))
    for name, value in straight.arrays().items():
        np.testing.assert_array_equal(resumed.arrays()[name], value, err_msg=name)
    for a, b in zip(jax.tree_util.tree_leaves(straight.final_state.replay),
                    jax.tree_util.tree_leaves(resumed.final_state.replay)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_the_stored_transitions_read_alike_from_a_uniform_and_a_prioritised_memory():
    example = replay.Transition(jnp.zeros(2), jnp.zeros(1), jnp.zeros(()), jnp.zeros(2),
                                jnp.zeros((), bool))
    uniform = replay.add(replay.init(4, example), example._replace(reward=jnp.float32(2.0)))
    wrapped = prioritized.PrioritizedReplay(uniform, jnp.zeros(8), jnp.float32(1.0))
    for memory in (uniform, wrapped):
        assert float(replay.transitions(memory).reward[0]) == 2.0
