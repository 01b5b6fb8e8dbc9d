"""The critic_ranking analysis: its spec's validation, the critic asked on a grid of
actions, dead units, and the sentence the book pastes."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ddpg import critic_ranking, dead_critics, networks
from ddpg.experiments import load_registry
from ddpg.networks import Network
from ddpg.train import make_agent

SPEC = {"kind": "critic_ranking", "experiment": "sparse_k4_warmup10k", "steps": 20000,
        "trials": [0, 1], "actions": 5}


def _resolve(**change):
    return critic_ranking.resolve("x", {**SPEC, **change}, "experiments.yaml", load_registry())


def test_the_spec_cuts_the_full_config_and_refuses_bad_fields_by_name():
    spec = _resolve()
    full = load_registry().resolve("sparse_k4_warmup10k", "full")
    assert spec.experiment.run.total_steps == 20000 and spec.experiment.run.seeds == (0, 1)
    assert spec.experiment.agent == full.agent and spec.experiment.task == full.task
    assert spec.experiment.run.eval_every == full.run.eval_every
    np.testing.assert_array_equal(spec.grid, [-1, -0.5, 0, 0.5, 1])
    assert _resolve(steps=30000).config_hash != spec.config_hash
    for field, value, message in [
            ("experiment", "nope", "experiment: unknown 'nope'; allowed: baseline"),
            ("experiment", "dqn", "experiment: must be a DDPG experiment"),
            ("steps", 15000, "steps: must be a multiple of the experiment's eval_every"),
            ("trials", [0, 10], r"trials: must be a list of distinct trials of the full profile \(0-9\)"),
            ("actions", 4, "actions: must be an odd integer >= 3"),
            ("colour", 1, "colour: unknown field")]:
        with pytest.raises(ValueError, match=f"analysis 'x': {message}"):
            _resolve(**{field: value})


def _state():
    experiment = load_registry().resolve("sparse_k4_warmup10k", "smoke")
    agent = make_agent(experiment.agent, experiment.task)
    return experiment.agent, agent.init(jax.random.PRNGKey(0))


def test_the_critic_is_asked_at_the_actors_action_and_on_the_grid():
    config, state = _state()
    obs = np.asarray(jax.random.normal(jax.random.PRNGKey(1), (7, 4)))
    grid = np.linspace(-1, 1, 5, dtype=np.float32)
    action, q_actor, q_grid, alive = critic_ranking.critic_values(config, state, obs, grid)
    assert action.shape == q_actor.shape == (7,) and q_grid.shape == (7, 5)
    critic = networks.make_critic(config.critic_hidden, config.batch_norm,
                                  config.critic_final_init, config.critic_action_layer)
    at_one, _ = critic.apply(state.critic.params, state.critic.state, jnp.asarray(obs),
                             jnp.ones((7, 1)), False)
    np.testing.assert_allclose(q_grid[:, -1], np.asarray(at_one), rtol=1e-5, atol=1e-7)
    assert np.ptp(q_grid, axis=1).min() > 0.0  # a fresh critic depends on the action
    assert 0 < alive[0] <= config.critic_hidden[0] and 0 < alive[1] <= config.critic_hidden[1]
    # Every unit of the layer where the action enters switched off: Q is its final bias.
    params = state.critic.params
    dead = dict(params, hidden_1=dict(params["hidden_1"],
                                      b=jnp.full_like(params["hidden_1"]["b"], -1e6)))
    state = state._replace(critic=Network(dead, state.critic.state))
    _, q_actor, q_grid, alive = critic_ranking.critic_values(config, state, obs, grid)
    assert alive[1] == 0 and (np.ptp(q_grid, axis=1) == 0.0).all()
    np.testing.assert_array_equal(q_grid[:, 0], np.full(7, params["q"]["b"][0]))


def _stored():
    grid = np.linspace(-1, 1, 5, dtype=np.float32)
    pinned_flat = np.full((4, 5), -2.0)
    rail_best = np.tile(np.array([-3.0, -2.5, -2.0, -1.5, -1.0]), (4, 1))  # rises to a = 1
    return {"grid": grid, "trials": np.array([3, 5]),
            "action": np.array([[1.0] * 4, [0.5, 0.3, 0.2, 0.1]]),
            "q_actor": np.array([[-2.0] * 4, [-1.75, -1.85, -1.9, -1.95]]),
            "q_grid": np.stack([pinned_flat, rail_best]),
            "alive": np.array([[395, 0], [400, 120]])}


def test_rankings_and_the_sentence_read_the_stored_arrays():
    found = dead_critics.rankings(_stored())
    assert found == [dead_critics.Ranking(3, True, (395, 0), 1.0, 0.0, 0.0),
                     dead_critics.Ranking(5, False, (400, 120), 0.0, 0.125, 1.0)]
    assert dead_critics.table_rows(found, (400, 300))[1] == {
        "trial": "5", "pinned": "no", "live units per hidden layer": "400 of 400 / 120 of 300",
        "steps with Q flat in a": "0%", "median Q(s, pi(s)) - Q(s, 0)": "+0.1250",
        "steps with the actor's rail best": "100%"}
    text = dead_critics.dead_sentence(found, (400, 300), 1, 0.03)
    assert text.startswith(
        "On the states of their actor's fresh episode, the critics with no live unit left in "
        "a hidden layer where the action has entered (of 300 units): 1 of the 1 pinned on "
        "it, and 0 of the 1 not pinned on it. Such a critic returns one number whatever the "
        "action")
    assert dead_critics.dead_sentence(found[1:], (400, 300), 1, 0.03) == (
        "On the states of their actor's fresh episode, the critics with no live unit left in "
        "a hidden layer where the action has entered (of 300 units): 0 of the 1 not pinned "
        "on it.")
