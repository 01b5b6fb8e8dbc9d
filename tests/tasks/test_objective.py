"""What the reward asks of the pole: the trajectory search and its declared analysis."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ddpg.experiments import analyses as analysis, analysis_run
from ddpg.experiments.loading import ExperimentNotRun, load_analysis
from tasks import objective
from tasks.cartpole_mjx import CartPoleMJX
from tasks.config import TaskConfig

SHORT = TaskConfig(episode_length=200)  # 2 s


def test_knot_schedule_interpolates_and_stops_after_its_span():
    forces = np.asarray(objective.knot_schedule(jnp.array([[0.0, 1.0, -1.0]]), 8, 0.5, 2.0))
    # Knots at 0, 1, 2 s; control steps at 0, 0.5, ..., 3.5 s; zero after the span.
    np.testing.assert_allclose(forces[0], [0.0, 0.5, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0], atol=1e-6)


def test_hanging_still_scores_the_closed_form_return():
    """From the exact hanging start with no push the pole stays down: r = -0.5 each step,
    so J = -0.5 (1 - gamma^H) / (1 - gamma)."""
    got, undiscounted = objective.hanging_still_returns(
        SHORT, [objective.Setting("handcrafted", {}, 0.99), objective.Setting("handcrafted", {}, 1.0)])
    assert got == pytest.approx(-0.5 * (1 - 0.99**200) / 0.01, rel=1e-5)
    assert undiscounted == pytest.approx(-100.0, rel=1e-5)


@pytest.mark.parametrize("control_timestep", [0.01, 0.05])
def test_lqr_feedback_holds_the_pole_on_the_twin(control_timestep):
    task = TaskConfig(control_timestep=control_timestep,
                      episode_length=int(round(5 / control_timestep)))
    env = CartPoleMJX(task)
    gain = jnp.asarray(objective.lqr_gain(env), jnp.float32)

    @jax.jit
    def final_state(feedback):
        def body(state, _):
            a = jnp.clip(-gain @ env.state(state), -1, 1) * feedback
            return env.step(state, a)[0], None

        start = env.from_qpos_qvel(jnp.array([0.2, 0.2]), jnp.array([0.0, 0.2]))
        return env.state(jax.lax.scan(body, start, None, length=task.episode_length)[0])

    final = np.asarray(final_state(1.0))
    assert abs(final[1]) < 0.01 and abs(final[0]) < 0.05, final  # upright, cart centred
    fallen = np.asarray(final_state(0.0))  # without the feedback the pole falls
    assert abs(fallen[1]) > 1.0, fallen


def test_classes_admit_only_their_own_sequences():
    """A pumping sequence that brings the pole up is a swing-up (held by the feedback) and
    is refused by the class that never comes up; hanging still is the reverse."""
    task = TaskConfig(episode_length=600)
    env = CartPoleMJX(task)
    gain = objective.lqr_gain(env)
    up = objective.make_rollout(env, "swing_up", gain, 5.0)
    # The same knot times: up to the capture both classes apply the very same forces.
    down = objective.make_rollout(env, "never_up", gain, 5.0)
    rng = np.random.default_rng(0)
    search = objective.SearchConfig(population=32, elites=4, feasibility_iterations=12)
    pump = objective._feasibility_search(up, search, rng, "swing_up")
    knots = np.stack([pump] * 2)
    states, _, feasible, _ = up(knots)
    assert feasible.all() and abs(states[0, -1, 1]) < 0.1
    _, _, admitted, _ = down(knots)
    assert not admitted.any()
    still_states, _, still_ok, _ = down(np.zeros((2, 25)))
    assert still_ok.all() and np.min(np.abs(still_states[0, :, 1])) > math.pi - 0.05
    _, _, still_up, _ = up(np.zeros((2, 25)))
    assert not still_up.any()


def _tiny(iterations=2):
    """An edit of the declared registry: one tiny reward_objective analysis."""
    def edit(spec):
        spec["analyses"] = {"tiny": {
            "kind": "reward_objective", "control_timesteps": [0.05], "episode_seconds": 2,
            "discounts": [0.99], "rewards": [{"reward": "handcrafted"}],
            "search": {"population": 8, "elites": 2, "iterations": iterations,
                       "feasibility_iterations": 2}}}
    return edit


def test_analysis_is_stored_loaded_and_never_read_when_stale(declared_registry):
    registry = declared_registry(_tiny())
    spec = registry.resolve_analysis("tiny")
    with pytest.raises(ExperimentNotRun, match="run it first: python -m ddpg analyse tiny"):
        load_analysis("tiny", registry)
    result = analysis_run.run(spec, show_progress=False)
    assert result["returns"].shape == (1, 1, 1, 2)
    # Staying down is found (hanging still is among the samples): at least hanging's return.
    assert result["returns"][0, 0, 0, 1] >= result["hanging_still"][0, 0, 0] - 1e-9
    loaded = load_analysis("tiny", registry)
    np.testing.assert_array_equal(loaded["returns"], result["returns"])
    assert loaded["manifest"]["config_hash"] == spec.config_hash
    assert loaded["states_0"].shape == (1, 1, 2, 40, 4)
    # Another setting of the search is another result: the stored one is not read.
    other = declared_registry(_tiny(iterations=3))
    with pytest.raises(ExperimentNotRun):
        load_analysis("tiny", other)


@pytest.mark.parametrize("change,message", [
    ({"kind": "sweep"}, "kind: unknown 'sweep'; allowed: reward_objective"),
    ({"control_timesteps": [0.015]}, "control_timesteps: control_timestep: must be a positive multiple"),
    ({"discounts": [1.5]}, "discounts: must be a non-empty list of numbers in \\(0, 1\\]"),
    ({"rewards": [{"reward": "dense"}]}, "rewards: reward: unknown name 'dense'"),
    ({"search": {"popsize": 3}}, "search: unknown field 'popsize'"),
    ({"colour": 1}, "colour: unknown field"),
])
def test_bad_analysis_spec_names_the_field(change, message):
    spec = {"kind": "reward_objective", "control_timesteps": [0.01], "episode_seconds": 1,
            "discounts": [0.99], "rewards": [{"reward": "handcrafted"}], **change}
    with pytest.raises(ValueError, match=message):
        analysis.resolve("x", spec, "experiments.yaml")
