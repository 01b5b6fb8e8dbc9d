"""Tables for the book, computed from the code (never typed)."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from ddpg import networks, noise
from ddpg.config import DDPGConfig

# (row label of the thesis's Table 4.1, config field, note)
TABLE_4_1_ROWS = [
    ("Minibatch size m", "batch_size", ""),
    ("Policy learning rate", "actor_learning_rate", "step size for Adam"),
    ("Critic learning rate", "critic_learning_rate", "step size for Adam"),
    ("Policy weight decay", "actor_weight_decay", ""),
    ("Critic weight decay", "critic_weight_decay", "L2 cost for each parameter"),
    ("Target update rate tau", "target_update_rate", ""),
    ("Replay memory size", "replay_capacity", "older transitions are discarded"),
    ("Exploration noise sigma", "noise_sigma", ""),
    ("Exploration noise reversion rate theta", "noise_theta", ""),
    ("Exploration noise time step dt", "noise_dt", "not in the thesis: the author's code"),
    ("Reward discount gamma", "discount", ""),
    ("Warm-up time", "warmup_steps", "time steps until training starts"),
    ("Policy final layer U(+-x)", "actor_final_init", "not in the thesis: the author's code"),
    ("Critic final layer U(+-x)", "critic_final_init", "not in the thesis: the author's code"),
    ("Last step of an episode", "time_limit", "not in the thesis: the author's code"),
]


def table_4_1(config: DDPGConfig | None = None) -> list[tuple[str, object, str]]:
    """Rows (hyperparameter, value, note) of Table 4.1, read from the config."""
    config = config or DDPGConfig()
    rows = []
    for label, field, note in TABLE_4_1_ROWS:
        if field == "noise_theta":
            var = noise.ou_stationary_variance(config.noise_sigma, config.noise_theta,
                                               config.noise_dt)
            note = f"stationary noise variance {var:.3f}"
        rows.append((label, getattr(config, field), note))
    return rows


def parameter_counts(config: DDPGConfig | None = None, observation_size: int = 4) -> dict:
    """Parameters of each network, read from the initialised Haiku modules."""
    config = config or DDPGConfig()
    obs, act = jnp.zeros((1, observation_size)), jnp.zeros((1, 1))
    actor = networks.make_actor(config.actor_hidden)
    critic = networks.make_critic(config.critic_hidden)
    a_params, _ = actor.init(jax.random.PRNGKey(0), obs, True)
    c_params, _ = critic.init(jax.random.PRNGKey(0), obs, act, True)
    layers = lambda p: {name: sum(int(v.size) for v in layer.values()) for name, layer in p.items()}
    return {"actor": networks.count_parameters(a_params), "critic": networks.count_parameters(c_params),
            "actor_layers": layers(a_params), "critic_layers": layers(c_params)}
