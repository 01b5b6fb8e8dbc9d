"""Each reward against hand-computed values on hand-built states, in NumPy and in jitted JAX."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from dm_control import suite

from tasks.rewards import handcrafted_terms, make_reward, reward_parameters

UPRIGHT = (0.0, 0.0, 0.0, 0.0)
HANGING = (0.0, -math.pi, 0.0, 0.0)

# (reward, params, state, action, value computed by hand)
CASES = [
    # 0.5 cos s1 - 0.03 a^2 - 0.015 |s0| - 0.2 s3^2
    ("handcrafted", {}, UPRIGHT, 0.0, 0.5),
    ("handcrafted", {}, HANGING, 0.0, -0.5),
    ("handcrafted", {}, (1.0, 0.0, 0.3, 0.0), 0.5, 0.5 - 0.0075 - 0.015),
    ("handcrafted", {}, (-1.0, 0.0, 0.0, 0.0), 0.0, 0.485),
    ("handcrafted", {}, (0.0, math.pi / 2, 0.0, 5.0), -1.0, 0.0 - 0.03 - 5.0),
    ("handcrafted", {"shift": -0.5}, UPRIGHT, 0.0, 0.0),
    # k (|s1| < threshold) - 0.03 a^2
    ("sparse", {}, UPRIGHT, 0.0, 1.0),
    ("sparse", {}, (0.5, 0.005, 0.0, 3.0), 0.0, 1.0),
    ("sparse", {}, (0.0, -0.02, 0.0, 0.0), 0.0, 0.0),
    ("sparse", {}, HANGING, 1.0, -0.03),
    ("sparse", {"magnitude": 4.0}, UPRIGHT, 0.5, 4.0 - 0.0075),
    ("sparse", {"magnitude": 4.0, "threshold": 0.1}, (0.0, 0.05, 0.0, 0.0), 0.0, 4.0),
    ("sparse", {"shift": -1.0}, HANGING, 0.0, -1.0),
    # dm_control: upright * small_control * small_velocity * centered
    ("swingup", {}, UPRIGHT, 0.0, 1.0),
    ("swingup", {}, HANGING, 0.0, 0.0),
    # off-centre one margin (2 m): centered = (1 + 0.1) / 2; a = 0.5: (4 + 0.75) / 5
    ("swingup", {}, (2.0, 0.0, 0.0, 0.0), 0.5, 0.55 * 0.95),
    # spinning at one margin (5 rad/s): (1 + 0.1) / 2; horizontal pole: 0.5; a = 1: 4 / 5
    ("swingup", {}, (0.0, math.pi / 2, 0.0, 5.0), 1.0, 0.5 * 0.8 * 0.55),
    ("swingup_sparse", {}, UPRIGHT, 0.0, 1.0),
    ("swingup_sparse", {}, (0.2, 0.05, 0.0, 9.0), 1.0, 1.0),
    ("swingup_sparse", {}, (0.3, 0.0, 0.0, 0.0), 0.0, 0.0),
    ("swingup_sparse", {}, (0.0, 0.2, 0.0, 0.0), 0.0, 0.0),
    ("swingup_sparse", {"shift": 2.0}, HANGING, 0.0, 2.0),
]


@pytest.mark.parametrize("name,params,state,action,expected", CASES)
def test_reward_numpy(name, params, state, action, expected):
    r = make_reward(name, params)(np.array(state), np.array([action]))
    assert r == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("name,params,state,action,expected", CASES)
def test_reward_jax_jit(name, params, state, action, expected):
    fn = jax.jit(make_reward(name, params))
    r = fn(jnp.array(state, jnp.float32), jnp.array([action], jnp.float32))
    assert isinstance(r, jax.Array)
    assert float(r) == pytest.approx(expected, abs=1e-5)


def test_rewards_batch():
    states = np.array([UPRIGHT, HANGING])
    r = make_reward("handcrafted")(states, np.zeros((2, 1)))
    np.testing.assert_allclose(r, [0.5, -0.5])


@pytest.mark.parametrize("sparse", [False, True])
def test_swingup_rewards_equal_dm_controls_own(sparse):
    """Our rewrite of dm_control's rewards against dm_control itself, on random states."""
    env = suite.load("cartpole", "swingup_sparse" if sparse else "swingup")
    ours = make_reward("swingup_sparse" if sparse else "swingup")
    rng = np.random.default_rng(0)
    for _ in range(200):
        qpos = np.array([rng.uniform(-0.5, 0.5) if sparse else rng.uniform(-3, 3),
                         rng.uniform(-0.15, 0.15) if sparse and rng.random() < 0.5
                         else rng.uniform(-4, 4)])
        qvel = rng.uniform(-8, 8, 2)
        action = rng.uniform(-1, 1, 1)
        with env.physics.reset_context():
            env.physics.data.qpos[:] = qpos
            env.physics.data.qvel[:] = qvel
        env.physics.set_control(action)
        expected = env.task.get_reward(env.physics)
        state = np.array([qpos[0], (qpos[1] + np.pi) % (2 * np.pi) - np.pi, qvel[0], qvel[1]])
        assert ours(state, action) == pytest.approx(expected, abs=1e-9)


def test_unknown_reward_and_parameter_fail_with_the_allowed_values():
    with pytest.raises(ValueError, match="reward: unknown name 'foo'; allowed: handcrafted"):
        make_reward("foo")
    with pytest.raises(ValueError, match="unknown parameter 'k' for reward 'sparse'; allowed: "
                                         "magnitude, threshold, action_cost, shift"):
        make_reward("sparse", {"k": 4})
    with pytest.raises(ValueError, match="reward_params.magnitude: must be a number"):
        make_reward("sparse", {"magnitude": "four"})
    with pytest.raises(ValueError, match="threshold: must be > 0"):
        make_reward("sparse", {"threshold": 0.0})


def test_every_reward_takes_a_shift():
    for name in ("handcrafted", "sparse", "swingup", "swingup_sparse"):
        assert "shift" in reward_parameters(name)


def test_the_handcrafted_terms_are_the_thesis_formula_and_sum_to_the_reward():
    rng = np.random.default_rng(1)
    states, actions = rng.uniform(-3, 3, (50, 4)), rng.uniform(-1, 1, (50, 1))
    params = {"spin_cost": 0.03, "shift": 0.7}
    terms = handcrafted_terms(states, actions, **params)
    np.testing.assert_allclose(sum(terms.values()), make_reward("handcrafted", params)(states, actions),
                               rtol=0, atol=1e-12)
    # Hanging still: only the pole term (-0.5) and the shift.
    hanging = handcrafted_terms(HANGING, np.zeros(1), **params)
    assert {k: float(v) for k, v in hanging.items()} == pytest.approx(
        {"pole": -0.5, "action": 0.0, "position": 0.0, "spin": 0.0, "shift": 0.7})
    with pytest.raises(ValueError, match=r"params: unknown \['k'\] for reward 'handcrafted'; "
                                         "allowed: cos_weight, action_cost"):
        handcrafted_terms(HANGING, np.zeros(1), k=4.0)
    one = handcrafted_terms(np.array([-2.0, 0.0, 0.0, 3.0]), np.array([0.5]))
    assert {k: float(v) for k, v in one.items()} == pytest.approx(
        {"pole": 0.5, "action": -0.03 * 0.25, "position": -0.015 * 2, "spin": -0.2 * 9,
         "shift": 0.0})
