"""Where a stored actor's gradient through its tanh is exactly zero: the pre-activation,
float32's rounding of tanh, and the book's sentence about it."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ddpg.agents import networks
from ddpg.agents.networks import Network
from ddpg.book.forensics import saturation
from ddpg.book.forensics.saturation import Saturation
from ddpg.experiments.loading import Policy
from ddpg.experiments.registry import load_registry
from ddpg.training.train import make_agent


def test_the_unsquashed_actor_gives_the_pre_activation_of_the_same_parameters():
    actor = networks.make_actor((16, 8), 2)
    raw = networks.make_actor((16, 8), 2, squash=False)
    obs = jax.random.normal(jax.random.PRNGKey(1), (5, 3))
    params, state = actor.init(jax.random.PRNGKey(0), obs, False)
    # Large final weights, so that the tanh bends: a check that z is not the action itself.
    params = dict(params, action={k: v * 1e3 for k, v in params["action"].items()})
    a, _ = actor.apply(params, state, obs, False)
    z, _ = raw.apply(params, state, obs, False)
    assert np.abs(np.asarray(z)).max() > 1.0
    np.testing.assert_allclose(np.tanh(np.asarray(z)), np.asarray(a), rtol=1e-6, atol=1e-6)


def test_the_tanh_gradient_is_exactly_zero_where_float32_rounds_tanh_to_one():
    g = saturation.tanh_gradient(np.array([0.0, 3.0, -3.0, 20.0, -20.0, 100.0]))
    assert g[0] == 1.0
    np.testing.assert_allclose(g[1:3], 1.0 / np.cosh(3.0) ** 2, rtol=1e-5)
    assert (g[3:] == 0.0).all()
    # Where the flat tails begin on this backend: zero from there on, not just before, and
    # exactly where float32's tanh itself reaches 1 (any faithful float32 tanh is below 1
    # at 5, where 1 - tanh is 9e-5, far above float32's spacing of 6e-8 below 1).
    start = saturation.flat_from()
    assert start > 5.0
    assert float(jnp.tanh(jnp.float32(start))) == 1.0
    assert float(jnp.tanh(jnp.float32(start - 1e-3))) < 1.0
    assert (saturation.tanh_gradient(np.array([start, start + 0.5, -start])) == 0.0).all()
    assert saturation.tanh_gradient(np.array([start - 1e-3]))[0] > 0.0


def _policy(name: str) -> tuple:
    """A smoke experiment's freshly initialised agent: (experiment, agent, state)."""
    experiment = load_registry().resolve(name, "smoke")
    agent = make_agent(experiment.agent, experiment.task)
    return experiment, agent, agent.init(jax.random.PRNGKey(0))


def test_a_dqn_policy_is_refused_by_name():
    experiment, agent, state = _policy("dqn")
    with pytest.raises(ValueError, match="agent: saturation needs a DDPG actor.*DQNConfig"):
        saturation.preactivations(Policy(experiment, 0, agent, state), np.zeros((1, 5)))


def _policy_with_final_bias(bias: float) -> Policy:
    experiment, agent, state = _policy("baseline")
    params = state.actor.params
    final = {"w": jnp.zeros_like(params["action"]["w"]),
             "b": jnp.full_like(params["action"]["b"], bias)}
    actor = Network(dict(params, action=final), state.actor.state)
    return Policy(experiment, 0, agent, state._replace(actor=actor))


def test_an_actor_far_out_in_the_tanh_is_frozen_and_pinned_and_one_at_zero_is_neither():
    far = saturation.measure(_policy_with_final_bias(50.0), seed=3)
    assert far.steps == 1000
    assert far.median_abs_z == 50.0 and far.zero_share == 1.0 and far.frozen and far.pinned
    near = saturation.measure(_policy_with_final_bias(0.0), seed=3)
    assert near.median_abs_z == 0.0 and near.zero_share == 0.0
    assert not near.frozen and not near.pinned
    # Pinned by the rule but not frozen: tanh(4) = 0.9993 is full force, its gradient 1e-3.
    edge = saturation.measure(_policy_with_final_bias(4.0), seed=3)
    assert edge.pinned and edge.zero_share == 0.0 and not edge.frozen


def _s(trial, zero_share, pinned, z=10.0):
    return Saturation(trial, z, zero_share, 1000, pinned)


def test_the_sentence_counts_frozen_pinned_actors_and_the_zero_steps_of_the_rest():
    by_name = {"a": {0: _s(0, 1.0, True), 1: _s(1, 0.5, True), 2: _s(2, 0.1, False, 1.0)},
               "b": {0: _s(0, 1.0, True), 1: _s(1, 0.3, False, 2.0)}}
    assert saturation.frozen_sentence(by_name) == (
        "Of the 3 final actors pinned on their episode, 2 have a gradient through the tanh "
        "that is exactly zero on every step of it. The other one has it on 50% of its steps. "
        "The 2 not pinned have it on a median of 20% of theirs.")
    assert saturation.frozen_sentence({"b": {1: _s(1, 0.3, False)}}) == (
        "None of the 1 final actors is pinned on its episode. The 1 not pinned have it on a "
        "median of 30% of theirs.")
    by_name["b"][1] = _s(1, 1.0, False)
    assert saturation.frozen_sentence(by_name).endswith(
        "The 2 not pinned have it on a median of 55% of theirs; 1 of them on every step, "
        "saturated both ways and switching from rail to rail.")
    rows = saturation.table_rows(by_name)
    assert rows[0] == {"setting": "a", "pinned on the episode": "2 of 3", "median |z|": "10.0",
                       "frozen (tanh' = 0 on every step)": "1 of 3",
                       "steps with tanh' = 0": "53%"}


def test_the_sparse_sentence_says_when_a_pinned_actor_is_held_by_something_else():
    both = {"k4": {0: _s(0, 1.0, True), 1: _s(1, 0.4, True), 2: _s(2, 0.0, False)}}
    assert saturation.pinned_frozen_sentence(both) == (
        "Pinned on a fresh episode, and of those frozen (a zero gradient through the tanh on "
        "every step): k4, 2 and 1 of 3. A pinned actor that is not frozen has a nonzero "
        "gradient through its tanh, so its tanh alone does not hold it at the rail: what "
        "reaches its weights is that gradient times the critic's slope dQ/da, and a product "
        "far below Adam's epsilon, 1e-08, moves them little.")
    frozen = {"k4": {0: _s(0, 1.0, True), 2: _s(2, 1.0, False)}, "k1": {0: _s(0, 0.0, False)}}
    assert saturation.pinned_frozen_sentence(frozen) == (
        "Pinned on a fresh episode, and of those frozen (a zero gradient through the tanh on "
        "every step): k4, 1 and 1 of 2; k1, 0 and 0 of 1.")
