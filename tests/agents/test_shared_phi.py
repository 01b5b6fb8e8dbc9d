"""The shared preprocessing network phi (the thesis's Figure 6.1): each step moves phi and
only its own head; the parameter counts beside the thesis's Figure 4.2; the heads train;
the policy is stored and restored with phi; bad settings are named."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ddpg.agents import networks, replay
from ddpg.agents.config import DDPGConfig
from ddpg.agents.ddpg import make_ddpg
from ddpg.agents.shared_phi import build_shared_phi
from ddpg.training import outputs
from ddpg.training.mjx_loop import train_mjx
from ddpg.training.run_config import RunConfig
from tasks.cartpole_mjx import CartPoleMJX
from tasks.config import TaskConfig

OBS = 4  # the thesis's state: x, x', angle, angle'


def _batch(n=16, seed=0):
    rng = np.random.default_rng(seed)
    f = lambda *shape: jnp.asarray(rng.normal(size=shape), jnp.float32)
    return replay.Transition(f(n, OBS), jnp.asarray(rng.uniform(-1, 1, (n, 1)), jnp.float32),
                             f(n), f(n, OBS), jnp.zeros(n, jnp.bool_))


def _changed(a, b):
    return any(not np.array_equal(x, y) for x, y in
               zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)))


@pytest.mark.parametrize("heads", [False, True])
def test_each_step_moves_phi_and_its_own_head_only(heads):
    weights = dict(value_head_weight=0.5, model_head_weight=0.5) if heads else {}
    steps = build_shared_phi(DDPGConfig(shared_phi=True, **weights), OBS)
    state = steps.agent.init(jax.random.PRNGKey(0))
    batch = _batch()
    y = steps.agent.targets(state, batch)
    after_critic, _, _ = steps.critic_step(state, batch, y)
    assert _changed(state.phi.params, after_critic.phi.params)
    assert _changed(state.critic.params, after_critic.critic.params)
    assert not _changed(state.actor.params, after_critic.actor.params)
    after_actor, _ = steps.actor_step(state, batch)
    assert _changed(state.phi.params, after_actor.phi.params)
    assert _changed(state.actor.params, after_actor.actor.params)
    assert not _changed(state.critic.params, after_actor.critic.params)
    if heads:
        assert {"value", "model_hidden", "model"} <= set(state.critic.params)
        # The heads' losses reach phi too: without them, the critic's step moves it otherwise.
        plain = build_shared_phi(DDPGConfig(shared_phi=True), OBS)
        plain_state = state._replace(critic=networks.Network(
            {k: v for k, v in state.critic.params.items() if k in ("hidden_0", "q")}, {}),
            critic_opt=plain.agent.init(jax.random.PRNGKey(0)).critic_opt)
        without, _, _ = plain.critic_step(plain_state, batch, y)
        assert _changed(without.phi.params, after_critic.phi.params)


def test_the_actors_step_reaches_phi_only_through_the_actor():
    """With the actor's head frozen at zero weights, its output is constant in phi, so a
    gradient that reached phi through the critic's path would still move phi: none does."""
    steps = build_shared_phi(DDPGConfig(shared_phi=True), OBS)
    state = steps.agent.init(jax.random.PRNGKey(1))
    frozen = jax.tree_util.tree_map(jnp.zeros_like, state.actor.params)
    state = state._replace(actor=networks.Network(frozen, {}))
    after, _ = steps.actor_step(state, _batch())
    assert not _changed(state.phi.params, after.phi.params)


def _count(tree):
    return networks.count_parameters(tree)


def test_the_parameter_counts_beside_the_thesiss_figure_4_2():
    plain = make_ddpg(DDPGConfig(), OBS).init(jax.random.PRNGKey(0))
    # Figure 4.2 says "about 130,000" per network: 400 and 300 units on a 4-d state.
    actor = (OBS * 400 + 400) + (400 * 300 + 300) + (300 + 1)
    critic = (OBS * 400 + 400) + ((400 + 1) * 300 + 300) + (300 + 1)
    assert (_count(plain.actor.params), _count(plain.critic.params)) == (actor, critic) == (122_601, 122_901)
    shared = build_shared_phi(DDPGConfig(shared_phi=True), OBS).agent.init(jax.random.PRNGKey(0))
    phi = OBS * 400 + 400
    assert _count(shared.phi.params) == phi == 2_000
    assert _count(shared.actor.params) + _count(shared.critic.params) + phi == actor + critic - phi
    # On a 4-d state the first layer is small: sharing it saves 2,000 of 245,502.
    heads = build_shared_phi(DDPGConfig(shared_phi=True, value_head_weight=1.0), OBS).agent.init(
        jax.random.PRNGKey(0))
    value, model = 400 + 1, (401 * 300 + 300) + (300 * OBS + OBS)
    assert _count(heads.critic.params) == _count(shared.critic.params) + value + model


def test_a_shared_phi_agent_learns_in_the_loop_and_its_stored_policy_acts_the_same():
    env = CartPoleMJX(TaskConfig(episode_length=10))
    config = DDPGConfig(actor_hidden=(16, 16), critic_hidden=(16, 16), batch_size=8,
                        replay_capacity=100, warmup_steps=20, shared_phi=True,
                        value_head_weight=1.0, model_head_weight=1.0)
    steps = build_shared_phi(config, env.observation_size)
    result = train_mjx(steps.agent, env, RunConfig(total_steps=40, seeds=(0,), eval_every=20,
                                                   eval_episodes=1))
    assert np.isfinite(result.train_metrics["critic_loss"][:, -1]).all()
    stored = outputs.flatten_params(result.final_state)
    assert any(k.startswith("phi/") for k in stored) and not any(k.startswith("critic/") for k in stored)
    template = steps.agent.init(jax.random.PRNGKey(5))
    restored = outputs.restore_params(template, {k: v for k, v in stored.items()}, trial=0)
    final = jax.tree_util.tree_map(lambda x: x[0], result.final_state)
    obs = jnp.asarray([0.1, -0.2, 0.3, 0.0, 0.5][:env.observation_size], jnp.float32)
    np.testing.assert_array_equal(steps.agent.greedy(restored, obs), steps.agent.greedy(final, obs))


@pytest.mark.parametrize("fields, message", [
    (dict(value_head_weight=1.0), "the heads sit on the shared layer phi"),
    (dict(shared_phi=True, critic_hidden=(300, 300)), "the first of one size"),
    (dict(shared_phi=True, critic_action_layer=0), "critic_action_layer 1 or more"),
    (dict(shared_phi=True, batch_norm="canonical"), "batch_norm 'off'"),
    (dict(shared_phi=True, critic_activation="leaky_relu"), "critic_activation 'relu'"),
    (dict(shared_phi=True, actor_saturation_penalty=1.0), "actor_saturation_penalty 0"),
])
def test_a_setting_a_shared_layer_cannot_have_is_named(fields, message):
    with pytest.raises(ValueError, match=message):
        DDPGConfig(**fields)
