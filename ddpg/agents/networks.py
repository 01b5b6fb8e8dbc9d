"""The networks of the thesis's Figure 4.2, in Haiku; the only module that builds them.

Every network is `hk.without_apply_rng(hk.transform_with_state(...))`, so that batch
normalization's running statistics live in the Haiku state (an empty dict when batch
norm is off) and ``is_training`` is a Python bool chosen at trace time.

Initialisation follows the thesis's author's code: hidden layers U(-1/sqrt(fan_in),
1/sqrt(fan_in)), final layers small (U(+-3e-3) in the policy, U(+-3e-4) in the critic), so
the initial policy and Q-values are near zero. `Network`, `copy_tree` and `soft_update`
(the target networks' low-pass update) serve both agents.
"""
from __future__ import annotations

from typing import NamedTuple

import haiku as hk
import jax
import jax.numpy as jnp
import optax


class Network(NamedTuple):
    """A network's parameters and its Haiku state, as both agents keep them."""

    params: hk.Params
    state: hk.State  # batch norm statistics; {} without batch norm


def copy_tree(tree):
    return jax.tree_util.tree_map(jnp.copy, tree)


def soft_update(target: Network, online: Network, rate: float) -> Network:
    """theta' <- tau theta + (1 - tau) theta' (Algorithm 2, lines 12-13; Algorithm 1,
    line 11); rate 1 copies.
    Batch-norm statistics are filtered the same way as the weights; integer leaves (the
    statistics' step counters) are copied."""
    def mix(t, o):
        if jnp.issubdtype(t.dtype, jnp.floating):
            return optax.incremental_update(o, t, rate)
        return o

    return jax.tree_util.tree_map(mix, target, online)


def final_init(scale):
    return hk.initializers.RandomUniform(-scale, scale)


def _batch_norm(name):
    # Decay 0.99 and eps 1e-3: TensorFlow's defaults, which the thesis's code used (the
    # moving averages are debiased here, not there: `fresh_batch_norm_state` says what
    # that changes).
    return hk.BatchNorm(create_scale=True, create_offset=True, decay_rate=0.99, eps=1e-3,
                        name=name)


def _layer_norm(name):
    # Over each unit's pre-activations of one sample: no batch statistics, no state.
    return hk.LayerNorm(axis=-1, create_scale=True, create_offset=True, name=name)


class WeightNormLinear(hk.Module):
    """A linear layer with weight normalization (Salimans and Kingma 2016), w = g v / ||v||
    per output unit: the direction v and the length g are learned apart. g starts at
    ||v||, so at initialisation the layer is the plain one (the same v and b, drawn in the
    same order from the same keys): only the parameterisation changes, not the network."""

    def __init__(self, size, w_init, b_init, name=None):
        super().__init__(name=name)
        self.size, self.w_init, self.b_init = size, w_init, b_init

    def __call__(self, x):
        v = hk.get_parameter("w", [x.shape[-1], self.size], x.dtype, init=self.w_init)
        g = hk.get_parameter("g", [self.size], x.dtype,
                             init=lambda shape, dtype: jnp.linalg.norm(v, axis=0).astype(dtype))
        b = hk.get_parameter("b", [self.size], x.dtype, init=self.b_init)
        return x @ (v * (g / jnp.linalg.norm(v, axis=0))) + b


def linear(size, name, fan_in, weight_norm=False):
    """A hidden layer, weights and biases U(-1/sqrt(fan_in), 1/sqrt(fan_in)) with the fan-in
    of the layer (the DDPG paper's rule, and PyTorch's default for nn.Linear); with
    `weight_norm`, the same layer parameterised as w = g v / ||v||."""
    limit = fan_in ** -0.5
    init = hk.initializers.RandomUniform(-limit, limit)
    if weight_norm:
        return WeightNormLinear(size, w_init=init, b_init=init, name=name)
    return hk.Linear(size, w_init=init, b_init=init, name=name)


def _normalise(mode, i, is_training, x, before_action=True):
    """Hidden layer i's pre-activation, normalised as `mode` says: batch norm (canonical
    everywhere; ddpg_paper only before the action enters) or layer norm (where canonical
    batch norm is). Weight normalization acts on the weights instead (`linear`)."""
    if mode == "canonical" or (mode == "ddpg_paper" and before_action):
        return _batch_norm(f"bn_{i}")(x, is_training)
    if mode == "layer_norm":
        return _layer_norm(f"ln_{i}")(x)
    return x


def make_actor(hidden=(400, 300), action_size=1, batch_norm="off", final_layer_init=3e-3,
               squash=True):
    """pi(s | xi): state -> tanh action in [-1, 1]^action_size.

    batch_norm ``canonical`` normalises each hidden pre-activation; ``ddpg_paper`` also
    normalises the state input (the paper: "all layers of the actor"); ``layer_norm``
    normalises each hidden pre-activation over its units; ``weight_norm`` parameterises
    each hidden layer's weights as g v / ||v|| (the final layer keeps its plain, small
    initialisation: its scale sets the initial policy, and normalising it would only
    reparameterise one small layer). squash=False returns the final layer's
    pre-activation z instead of tanh(z), with the same parameters: what the saturation
    penalty charges (`ddpg.make_ddpg`), and how deep in the tanh's flat tails an actor
    sits (`ddpg.book.forensics.saturation`).
    """

    def actor(obs, is_training):
        x = obs
        if batch_norm == "ddpg_paper":
            x = _batch_norm("bn_input")(x, is_training)
        for i, size in enumerate(hidden):
            x = linear(size, f"hidden_{i}", x.shape[-1], batch_norm == "weight_norm")(x)
            x = _normalise(batch_norm, i, is_training, x)
            x = jax.nn.relu(x)
        w_init = final_init(final_layer_init)
        z = hk.Linear(action_size, w_init=w_init, b_init=w_init, name="action")(x)
        return jnp.tanh(z) if squash else z

    return hk.without_apply_rng(hk.transform_with_state(actor))


# The leaky ReLU's slope below zero: the common default (PyTorch's, and jax.nn's), small
# enough that a unit's output is nearly a ReLU's, and a unit whose input is negative on
# every state still passes gradient.
LEAKY_SLOPE = 0.01
ACTIVATIONS = {"relu": jax.nn.relu,
               "leaky_relu": lambda x: jax.nn.leaky_relu(x, negative_slope=LEAKY_SLOPE)}


def make_critic(hidden=(400, 300), batch_norm="off", final_layer_init=3e-4, action_layer=1,
                hidden_outputs=False, activation="relu"):
    """Q(s, a | theta): the action joins the state features at hidden layer `action_layer`
    (1, the second layer, as in the thesis and the DDPG paper; 0 is the input, as in
    stable-baselines3 and TD3).

    batch_norm ``canonical`` normalises every hidden pre-activation; ``ddpg_paper``
    normalises the state input and the layers before the action enters; ``layer_norm``
    and ``weight_norm`` act on every hidden layer, as canonical batch norm does. With
    `hidden_outputs` the network returns its hidden layers' outputs (after the ReLU), a
    tuple, instead of Q: the same parameters, to see which units are alive. `activation`
    is the hidden non-linearity, a key of `ACTIVATIONS`.
    """
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation: unknown {activation!r}; allowed: {', '.join(ACTIVATIONS)}")
    nonlinearity = ACTIVATIONS[activation]

    def critic(obs, action, is_training):
        x, layers = obs, []
        if batch_norm == "ddpg_paper":
            x = _batch_norm("bn_input")(x, is_training)
        for i, size in enumerate(hidden):
            if i == action_layer:
                x = jnp.concatenate([x, action], axis=-1)  # the action enters here
            x = linear(size, f"hidden_{i}", x.shape[-1], batch_norm == "weight_norm")(x)
            x = _normalise(batch_norm, i, is_training, x, before_action=i < action_layer)
            x = nonlinearity(x)
            layers.append(x)
        if hidden_outputs:
            return tuple(layers)
        w_init = final_init(final_layer_init)
        return hk.Linear(1, w_init=w_init, b_init=w_init, name="q")(x)[..., 0]

    return hk.without_apply_rng(hk.transform_with_state(critic))


def make_q_network(hidden=(400, 300), num_actions=5, final_layer_init=3e-3):
    """DQN's Q(s, . | theta): state -> one value per discrete action (the thesis's Figure 3.1)."""

    def q_network(obs, is_training):
        del is_training  # same signature as the others; no batch norm here
        x = obs
        for i, size in enumerate(hidden):
            x = jax.nn.relu(linear(size, f"hidden_{i}", x.shape[-1])(x))
        w_init = final_init(final_layer_init)
        return hk.Linear(num_actions, w_init=w_init, b_init=w_init, name="q")(x)

    return hk.without_apply_rng(hk.transform_with_state(q_network))


def fresh_batch_norm_state(state: hk.State) -> hk.State:
    """Running statistics as TensorFlow starts them (mean 0, variance 1), for a state
    just returned by `init`.

    Haiku's `init` runs the network once on the example batch, which leaves that batch's
    statistics in the moving averages: with a one-row example the variance is 0, and in
    inference mode every normalised layer would then scale its input by 1/sqrt(eps),
    about 32, so the initial policy that acts through the warm-up would slam the cart
    from rail to rail. Resetting them makes inference-mode batch norm the identity (up to
    eps) until the first update, as in the thesis's TensorFlow code.

    One difference stays: Haiku debiases its moving averages (its counter is reset here
    too), TensorFlow's batch norm does not. After the first update the running variance
    is that minibatch's here and 0.99 + 0.01 v there; the two agree within 1% of the
    start's weight after about 460 updates (0.99^460 = 0.01)."""
    def reset(module, name, value):
        if module.endswith("var_ema") and name == "average":
            return jnp.ones_like(value)
        return jnp.zeros_like(value)

    return {module: {name: reset(module, name, value) for name, value in entries.items()}
            for module, entries in state.items()}


def count_parameters(params) -> int:
    return sum(int(p.size) for p in jax.tree_util.tree_leaves(params))
