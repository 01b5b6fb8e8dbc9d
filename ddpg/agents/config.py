"""Frozen configurations of the agents; their defaults are the thesis's Table 4.1.

A config is never mutated: `with_overrides` returns a new, validated one. Every
error names the field and what it allows.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import typing
from typing import Any, Mapping

BATCH_NORM_MODES = ("off", "canonical", "ddpg_paper", "layer_norm", "weight_norm")
NOISE_KINDS = ("ou", "none")
WARMUP_POLICIES = ("initial", "uniform")
TIME_LIMIT_MODES = ("terminal", "bootstrap")
CRITIC_ACTIVATIONS = ("relu", "leaky_relu")
REPLAY_SAMPLINGS = ("uniform", "prioritized")
# The allowed values of the fields that take a name (what `--help` lists).
CHOICES = {"batch_norm": BATCH_NORM_MODES, "noise": NOISE_KINDS,
           "warmup_policy": WARMUP_POLICIES, "time_limit": TIME_LIMIT_MODES,
           "critic_activation": CRITIC_ACTIVATIONS, "replay_sampling": REPLAY_SAMPLINGS}


@dataclasses.dataclass(frozen=True)
class DDPGConfig:
    """DDPG (the thesis's Algorithm 2). Defaults are its Table 4.1.

    Attributes:
      batch_size: minibatch size m.
      actor_learning_rate: Adam step size of the policy network.
      critic_learning_rate: Adam step size of the action-value network.
      actor_weight_decay: L2 cost per policy parameter (0.5 * c * sum p^2 in the loss).
      critic_weight_decay: L2 cost per critic parameter.
      target_update_rate: tau of the low-pass target update; 1 means no target network.
      replay_capacity: transitions kept; older ones are discarded.
      use_replay: False trains on the last `batch_size` transitions, in order.
      noise: ``ou`` (Ornstein-Uhlenbeck exploration noise) or ``none``.
      noise_sigma: OU diffusion sigma.
      noise_theta: OU reversion rate theta.
      noise_dt: OU time step, in units of one control step. 1 steps the process once per
        control step, M <- (1 - theta) M + N(0, sigma), as the thesis's author's code did
        (stationary variance 0.144, lag-one correlation 0.85, about 6 steps' memory); 0.01
        is the reading of stable-baselines3 and OpenAI baselines (variance 0.133, about
        670 steps' memory).
      discount: reward discount gamma.
      warmup_steps: environment steps that only fill the replay memory before training
        (the next step is the first one an update follows).
      warmup_policy: how to act during the warm-up: ``initial`` (the initial policy plus
        noise, as the thesis) or ``uniform`` (uniformly random actions, as stable-baselines3).
      actor_hidden: hidden layer sizes of the policy network.
      critic_hidden: hidden layer sizes of the critic.
      critic_action_layer: the hidden layer the action enters: 1 (the second, as the thesis
        and the DDPG paper) or 0 (with the state at the input, as stable-baselines3).
      actor_final_init: the policy's final layer (weights and biases) is drawn from
        U(-x, x): 3e-3 as the author's code and the DDPG paper; 1/sqrt(fan_in) is PyTorch's
        default, which stable-baselines3 uses.
      critic_final_init: the critic's final layer is drawn from U(-x, x): 3e-4 as the
        author's code (the DDPG paper says 3e-3).
      critic_activation: the critic's hidden non-linearity: ``relu`` (the thesis, the
        author's code, the DDPG paper) or ``leaky_relu`` (slope `networks.LEAKY_SLOPE`
        below zero: no unit stops passing gradient, so dead units cannot make the critic
        flat in the action; not the thesis, a remedy the book tries).
      actor_saturation_penalty: weight c of a cost on the policy's final pre-activation z
        beyond the tanh's working range, c * mean(sum(max(|z| - m, 0)^2)) with m =
        `losses.SATURATION_MARGIN` (tanh(m) = 0.995), added to the actor's loss. 0 (the
        thesis) adds nothing; above 0 the actor cannot sink deep into the tanh's flat tails,
        where no gradient of the critic reaches it, while every action up to 0.995 in size
        stays free of cost. Not the thesis: a remedy the book tries.
      time_limit: what the last step of an episode (always a time limit here) means to the
        TD target: ``terminal`` (y = r, as the author's replay memory stored it; a constant
        reward shift then changes what is learned) or ``bootstrap`` (y = r + gamma Q', the
        episode merely cut off, as stable-baselines3 treats time limits).
      batch_norm: the normalization: ``off``, batch norm ``canonical`` (before every
        hidden non-linearity of both networks) or ``ddpg_paper`` (the state input and every
        actor layer, and the critic's layers before the action enters); or, as the thesis's
        future work proposes for batch norm's noise, ``layer_norm`` (hk.LayerNorm where
        canonical batch norm is) or ``weight_norm`` (every hidden layer's weights as
        g v / ||v||, Salimans and Kingma 2016). Not in the thesis: the last two.
      replay_sampling: how a minibatch is drawn from the memory: ``uniform`` (the thesis)
        or ``prioritized`` (the proportional variant of Schaul et al. 2016, which the
        thesis's future work proposes: `ddpg.agents.prioritized`). Not in the thesis: the
        second, and the four priority fields below, which only it reads.
      priority_exponent: alpha: transition i is drawn with probability p_i^alpha / sum
        p^alpha (0 is uniform). 0.6, the paper's value for its proportional variant.
      priority_correction_start: beta at step 0 of the importance weights (N P(i))^-beta,
        which undo the prioritised draw's bias; 0.4, the paper's.
      priority_correction_steps: the step at which beta has risen linearly to 1 (the
        full correction): the experiment's budget.
      priority_epsilon: eps in p_i = |delta_i| + eps, so that no transition's chance of
        being drawn again falls to zero.
      shared_phi: the first hidden layer is one network phi under both the policy and
        the critic, trained by both their gradients (`ddpg.agents.shared_phi`; the
        thesis's future work, its Figure 6.1). Needs equal first layers, the action
        entering above phi, and no batch normalization.
      value_head_weight: with `shared_phi`, the weight of a value head V(s) on phi,
        regressed on the critic's TD target; 0 builds none.
      model_head_weight: with `shared_phi`, the weight of a model head M(s, a) on phi,
        regressed on the next state; 0 builds none.
    """

    batch_size: int = 32
    actor_learning_rate: float = 1e-4
    critic_learning_rate: float = 1e-3
    actor_weight_decay: float = 0.0
    critic_weight_decay: float = 1e-2
    target_update_rate: float = 1e-3
    replay_capacity: int = 500_000
    use_replay: bool = True
    noise: str = "ou"
    noise_sigma: float = 0.2
    noise_theta: float = 0.15
    noise_dt: float = 1.0
    discount: float = 0.99
    warmup_steps: int = 50_000
    warmup_policy: str = "initial"
    actor_hidden: tuple[int, ...] = (400, 300)
    critic_hidden: tuple[int, ...] = (400, 300)
    critic_action_layer: int = 1
    actor_final_init: float = 3e-3
    critic_final_init: float = 3e-4
    critic_activation: str = "relu"
    actor_saturation_penalty: float = 0.0
    batch_norm: str = "off"
    time_limit: str = "terminal"
    replay_sampling: str = "uniform"
    priority_exponent: float = 0.6
    priority_correction_start: float = 0.4
    priority_correction_steps: int = 1_000_000
    priority_epsilon: float = 1e-6
    shared_phi: bool = False
    value_head_weight: float = 0.0
    model_head_weight: float = 0.0

    def __post_init__(self):
        _check_types(self)
        _positive(self, "batch_size", "actor_learning_rate", "critic_learning_rate",
                  "replay_capacity", "noise_dt", "actor_final_init", "critic_final_init",
                  "priority_correction_steps", "priority_epsilon")
        _non_negative(self, "actor_weight_decay", "critic_weight_decay", "noise_sigma",
                      "noise_theta", "warmup_steps", "actor_saturation_penalty")
        _in_unit_interval(self, "target_update_rate", open_left=True)
        _in_unit_interval(self, "discount")
        _choice(self, "batch_norm", BATCH_NORM_MODES)
        _choice(self, "noise", NOISE_KINDS)
        _choice(self, "warmup_policy", WARMUP_POLICIES)
        _choice(self, "time_limit", TIME_LIMIT_MODES)
        _choice(self, "critic_activation", CRITIC_ACTIVATIONS)
        _choice(self, "replay_sampling", REPLAY_SAMPLINGS)
        _non_negative(self, "priority_exponent")
        _in_unit_interval(self, "priority_correction_start")
        if self.replay_sampling == "prioritized" and not self.use_replay:
            raise ValueError("replay_sampling: 'prioritized' needs a memory to draw from; "
                             "with use_replay False only 'uniform' is allowed")
        _layers(self, "actor_hidden")
        _layers(self, "critic_hidden")
        if not 0 <= self.critic_action_layer < len(self.critic_hidden):
            raise ValueError(f"critic_action_layer: must be a hidden layer of critic_hidden "
                             f"{self.critic_hidden!r}: 0 to {len(self.critic_hidden) - 1}, "
                             f"got {self.critic_action_layer!r}")
        _batch_fits(self)
        _non_negative(self, "value_head_weight", "model_head_weight")
        _shared_phi_fits(self)

    @property
    def memory_capacity(self) -> int:
        """Transitions the memory actually keeps: the last batch without replay."""
        return self.replay_capacity if self.use_replay else self.batch_size


@dataclasses.dataclass(frozen=True)
class DQNConfig:
    """DQN (the thesis's Algorithm 1) on a discretised action set.

    The thesis gives no DQN hyperparameters; these follow Table 4.1 where it applies
    (batch, critic learning rate, tau, memory, discount, warm-up).

    Attributes:
      batch_size: minibatch size m.
      learning_rate: Adam step size.
      weight_decay: L2 cost per parameter.
      target_update_rate: tau of the low-pass target LP(theta); 1 means no target network.
      replay_capacity: transitions kept.
      use_replay: False trains on the last `batch_size` transitions.
      discount: reward discount gamma.
      warmup_steps: environment steps that only fill the replay memory.
      hidden: hidden layer sizes of the Q-network (one output per action).
      num_actions: the actions are `num_actions` evenly spaced values in [-1, 1].
      epsilon_start: exploration probability at step 0.
      epsilon_end: exploration probability after `epsilon_decay_steps`.
      epsilon_decay_steps: steps of the linear decay of epsilon.
      time_limit: ``terminal`` or ``bootstrap``, as DDPGConfig's.
    """

    batch_size: int = 32
    learning_rate: float = 1e-3
    weight_decay: float = 0.0
    target_update_rate: float = 1e-3
    replay_capacity: int = 500_000
    use_replay: bool = True
    discount: float = 0.99
    warmup_steps: int = 50_000
    hidden: tuple[int, ...] = (400, 300)
    num_actions: int = 5
    epsilon_start: float = 1.0
    epsilon_end: float = 0.1
    epsilon_decay_steps: int = 100_000
    time_limit: str = "terminal"

    def __post_init__(self):
        _check_types(self)
        _positive(self, "batch_size", "learning_rate", "replay_capacity", "epsilon_decay_steps")
        _non_negative(self, "weight_decay", "warmup_steps")
        _in_unit_interval(self, "target_update_rate", open_left=True)
        _in_unit_interval(self, "discount")
        _in_unit_interval(self, "epsilon_start")
        _in_unit_interval(self, "epsilon_end")
        _choice(self, "time_limit", TIME_LIMIT_MODES)
        _layers(self, "hidden")
        if self.num_actions < 2:
            raise ValueError(f"num_actions: must be >= 2, got {self.num_actions!r}")
        _batch_fits(self)

    @property
    def memory_capacity(self) -> int:
        return self.replay_capacity if self.use_replay else self.batch_size


CONFIGS = {"ddpg": DDPGConfig, "dqn": DQNConfig}


def config_class(algorithm: str):
    if algorithm not in CONFIGS:
        raise ValueError(f"algorithm: unknown {algorithm!r}; allowed: {', '.join(CONFIGS)}")
    return CONFIGS[algorithm]


def with_overrides(config, overrides: Mapping[str, Any]):
    """A new config with `overrides` applied; strings (from a command line) are parsed
    to the field's type. Unknown fields fail with the allowed ones and a suggestion."""
    fields = {f.name: f for f in dataclasses.fields(config)}
    parsed = {}
    for name, value in overrides.items():
        if name not in fields:
            close = difflib.get_close_matches(name, fields, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"{type(config).__name__}: unknown field {name!r}{hint}; "
                             f"allowed: {', '.join(fields)}")
        parsed[name] = parse_value(name, _field_type(type(config), name), value)
    return dataclasses.replace(config, **parsed)


# Fields added after results were stored, each with the value that older code had built
# in. At that value a field is left out of `to_dict` (what is hashed and stored), so every
# result made before the field existed keeps its config hash and stays current; set to
# anything else, it is in, and the config is another one.
ADDED_FIELDS = {"critic_activation": "relu", "actor_saturation_penalty": 0.0,
                "replay_sampling": "uniform", "priority_exponent": 0.6,
                "priority_correction_start": 0.4, "priority_correction_steps": 1_000_000,
                "priority_epsilon": 1e-6, "shared_phi": False, "value_head_weight": 0.0,
                "model_head_weight": 0.0}


def all_fields(config) -> dict:
    """Every field of a config, tuples as lists."""
    return {k: (list(v) if isinstance(v, tuple) else v)
            for k, v in dataclasses.asdict(config).items()}


def to_dict(config) -> dict:
    """The config as it is hashed and stored: `all_fields` less the `ADDED_FIELDS` at the
    value they had before they were added (a config built from it is the same config)."""
    return {k: v for k, v in all_fields(config).items()
            if not (k in ADDED_FIELDS and v == ADDED_FIELDS[k])}


# --- validation helpers -------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def type_hints(cls) -> dict:
    """`typing.get_type_hints` of a config class, once per class: it evaluates every
    annotation afresh each call, and the registry validates hundreds of configs (it was
    most of the time of loading experiments.yaml). Callers must not change the dict."""
    return typing.get_type_hints(cls)


def _field_type(cls, name):
    return type_hints(cls)[name]


def parse_value(name, kind, value):
    """Parse a command-line string to `kind`; leave typed values to `_check_types`."""
    if not isinstance(value, str):
        if kind == tuple[int, ...] and isinstance(value, list):
            return tuple(value)
        return value
    try:
        if kind is bool:
            lowered = value.lower()
            if lowered not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError
            return lowered in ("true", "1", "yes")
        if kind is int:
            return int(value.replace("_", ""))
        if kind is float:
            return float(value)
        if kind == tuple[int, ...]:
            return tuple(int(v) for v in value.split(",") if v.strip())
        return value
    except ValueError:
        raise ValueError(f"{name}: cannot read {value!r} as {_type_name(kind)}") from None


def _type_name(kind) -> str:
    if kind == tuple[int, ...]:
        return "a comma-separated list of integers"
    return {bool: "a boolean (true/false)", int: "an integer", float: "a number",
            str: "a string"}.get(kind, str(kind))


def _check_types(config):
    hints = type_hints(type(config))
    for f in dataclasses.fields(config):
        value, kind = getattr(config, f.name), hints[f.name]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            object.__setattr__(config, f.name, float(value))
            continue
        ok = {
            bool: lambda v: isinstance(v, bool),
            int: lambda v: isinstance(v, int) and not isinstance(v, bool),
            float: lambda v: isinstance(v, float),
            str: lambda v: isinstance(v, str),
        }.get(kind, lambda v: isinstance(v, tuple) and all(
            isinstance(x, int) and not isinstance(x, bool) for x in v))(value)
        if not ok:
            raise ValueError(f"{f.name}: must be {_type_name(kind)}, got {value!r}")


def _positive(config, *names):
    for name in names:
        if getattr(config, name) <= 0:
            raise ValueError(f"{name}: must be > 0, got {getattr(config, name)!r}")


def _non_negative(config, *names):
    for name in names:
        if getattr(config, name) < 0:
            raise ValueError(f"{name}: must be >= 0, got {getattr(config, name)!r}")


def _in_unit_interval(config, name, open_left=False):
    value = getattr(config, name)
    if not ((0 < value) if open_left else (0 <= value)) or value > 1:
        interval = "(0, 1]" if open_left else "[0, 1]"
        raise ValueError(f"{name}: must be in {interval}, got {value!r}")


def _choice(config, name, allowed):
    if getattr(config, name) not in allowed:
        raise ValueError(f"{name}: unknown {getattr(config, name)!r}; allowed: {', '.join(allowed)}")


def _layers(config, name):
    value = getattr(config, name)
    if not value or any(v < 1 for v in value):
        raise ValueError(f"{name}: must be a non-empty list of positive sizes, got {value!r}")


def _shared_phi_fits(config):
    """What a shared first layer needs (`ddpg.agents.shared_phi`), each named as it fails."""
    if not config.shared_phi:
        if config.value_head_weight or config.model_head_weight:
            raise ValueError("value_head_weight, model_head_weight: the heads sit on the shared "
                             "layer phi; set shared_phi true, or both weights to 0")
        return
    if config.actor_hidden[0] != config.critic_hidden[0] or min(
            len(config.actor_hidden), len(config.critic_hidden)) < 2:
        raise ValueError(f"shared_phi: needs two or more hidden layers in each network, the "
                         f"first of one size; got actor_hidden {config.actor_hidden!r}, "
                         f"critic_hidden {config.critic_hidden!r}")
    if config.critic_action_layer < 1:
        raise ValueError("shared_phi: the action must enter the critic above phi: "
                         f"critic_action_layer 1 or more, got {config.critic_action_layer!r}")
    if config.batch_norm != "off":
        raise ValueError(f"shared_phi: allowed only with batch_norm 'off', got {config.batch_norm!r}")
    # phi is ReLU, for the actor as for the critic, and the shared agent's actor loss has no
    # saturation term: refused rather than silently ignored.
    if config.critic_activation != "relu":
        raise ValueError("shared_phi: phi, shared with the actor, is ReLU; allowed only with "
                         f"critic_activation 'relu', got {config.critic_activation!r}")
    if config.actor_saturation_penalty:
        raise ValueError("shared_phi: the shared agent has no saturation cost; allowed only "
                         f"with actor_saturation_penalty 0, got {config.actor_saturation_penalty!r}")


def _batch_fits(config):
    if config.use_replay and config.batch_size > config.replay_capacity:
        raise ValueError(f"batch_size: {config.batch_size} is larger than replay_capacity "
                         f"{config.replay_capacity}; allowed: batch_size <= replay_capacity")
