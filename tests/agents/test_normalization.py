"""Weight normalization and layer normalization, the thesis's future work for batch norm's
noise: the weight-normalised layer is invariant to the scale of v, equals the plain layer
at initialisation, and passes gradient to both g and v; both modes train a step."""
import haiku as hk
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ddpg.agents import networks
from ddpg.agents.config import DDPGConfig
from ddpg.agents.ddpg import make_ddpg
from ddpg.agents.replay import Transition

OBS = jax.random.normal(jax.random.PRNGKey(1), (7, 4))
ACTION = jax.random.uniform(jax.random.PRNGKey(2), (7, 1), minval=-1.0, maxval=1.0)


def _layer(weight_norm):
    init = hk.initializers.RandomUniform(-0.5, 0.5)

    def f(x):
        if weight_norm:
            return networks.WeightNormLinear(3, w_init=init, b_init=init, name="layer")(x)
        return hk.Linear(3, w_init=init, b_init=init, name="layer")(x)

    return hk.without_apply_rng(hk.transform(f))


def test_the_weight_normalised_layer_is_the_plain_one_at_initialisation():
    key = jax.random.PRNGKey(0)
    plain, normed = _layer(False), _layer(True)
    p, q = plain.init(key, OBS), normed.init(key, OBS)
    np.testing.assert_array_equal(q["layer"]["w"], p["layer"]["w"])  # v: the same draw
    np.testing.assert_array_equal(q["layer"]["b"], p["layer"]["b"])
    np.testing.assert_allclose(q["layer"]["g"], np.linalg.norm(p["layer"]["w"], axis=0), rtol=1e-6)
    np.testing.assert_allclose(normed.apply(q, OBS), plain.apply(p, OBS), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("scale", [0.1, 3.0, 250.0])
def test_the_weight_normalised_layer_ignores_the_scale_of_v(scale):
    layer = _layer(True)
    params = layer.init(jax.random.PRNGKey(0), OBS)
    scaled = {"layer": {**params["layer"], "w": params["layer"]["w"] * scale}}
    np.testing.assert_allclose(layer.apply(scaled, OBS), layer.apply(params, OBS), rtol=1e-5,
                               atol=1e-6)
    # The length g does change the output: the layer is not constant in its parameters.
    longer = {"layer": {**params["layer"], "g": params["layer"]["g"] * 2.0}}
    assert not np.allclose(layer.apply(longer, OBS), layer.apply(params, OBS))


def test_the_gradient_reaches_both_g_and_v():
    layer = _layer(True)
    params = layer.init(jax.random.PRNGKey(0), OBS)
    grads = jax.grad(lambda p: jnp.sum(layer.apply(p, OBS) ** 2))(params)["layer"]
    assert np.abs(grads["g"]).min() > 0 and np.abs(grads["w"]).max() > 0
    # The gradient of v is orthogonal to v, per unit: scaling v cannot lower the loss.
    np.testing.assert_allclose(np.sum(grads["w"] * params["layer"]["w"], axis=0), 0.0, atol=1e-4)


@pytest.mark.parametrize("mode", ["layer_norm", "weight_norm"])
def test_each_mode_builds_both_networks_where_canonical_batch_norm_is_and_trains(mode):
    actor = networks.make_actor((16, 8), 1, mode)
    critic = networks.make_critic((16, 8), mode)
    a_params, a_state = actor.init(jax.random.PRNGKey(0), OBS, True)
    c_params, c_state = critic.init(jax.random.PRNGKey(1), OBS, ACTION, True)
    assert a_state == {} and c_state == {}  # no running statistics: nothing depends on the batch
    hidden = {"layer_norm": {"ln_0", "ln_1"}, "weight_norm": set()}[mode]
    assert hidden <= set(a_params) and hidden <= set(c_params)
    if mode == "weight_norm":
        assert all("g" in a_params[f"hidden_{i}"] and "g" in c_params[f"hidden_{i}"] for i in (0, 1))
        assert "g" not in a_params["action"] and "g" not in c_params["q"]  # final layers plain
    # One sample's output does not depend on the others in its batch (unlike batch norm).
    alone, _ = actor.apply(a_params, a_state, OBS[:1], True)
    together, _ = actor.apply(a_params, a_state, OBS, True)
    np.testing.assert_allclose(alone, together[:1], rtol=1e-5, atol=1e-6)
    config = DDPGConfig(actor_hidden=(16, 8), critic_hidden=(16, 8), batch_size=7,
                        replay_capacity=50, warmup_steps=0, batch_norm=mode)
    agent = make_ddpg(config, 4)
    state = agent.init(jax.random.PRNGKey(3))
    batch = Transition(OBS, ACTION, jnp.ones(7), OBS, jnp.zeros(7, bool))
    new, metrics = jax.jit(agent.update)(state, batch)
    assert np.isfinite(float(metrics["critic_loss"]))
    moved = jax.tree_util.tree_map(lambda a, b: bool(jnp.any(a != b)), state.critic.params,
                                   new.critic.params)
    assert any(jax.tree_util.tree_leaves(moved))


def test_the_plain_and_batch_norm_networks_are_unchanged_by_the_new_modes():
    """The modes added beside batch norm leave the others' parameters as they were."""
    for mode, extra in (("off", set()), ("canonical", {"bn_0", "bn_1"})):
        params, _ = networks.make_actor((16, 8), 1, mode).init(jax.random.PRNGKey(0), OBS, True)
        assert set(params) == {"hidden_0", "hidden_1", "action"} | extra
        assert all(set(params[f"hidden_{i}"]) == {"w", "b"} for i in (0, 1))
