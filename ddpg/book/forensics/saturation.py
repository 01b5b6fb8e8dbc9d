"""How deep in its tanh's flat tails a stored actor sits, and where its gradient is zero.

DDPG's actor ends in a = tanh(z). The actor's update (the thesis's Algorithm 2, line 11)
reaches every weight through dQ/da * tanh'(z), and in float32 tanh(z) is exactly +-1 once
|z| passes a bound (`flat_from`: about 8 with XLA's tanh on the CPU, where the exact value
would still round below 1 up to about 9), where JAX's derivative 1 - tanh(z)^2 is exactly
zero. In
such a state no critic, whatever action it ranks highest, can move the actor's output:
Adam rescales a small gradient to a step of about its learning rate, but a zero gradient
stays zero. An actor "pinned at full force" (`ddpg.book.measures.pinned`) may sit there with a
gradient that is merely small, or exactly zero; this module measures which.

Each trial's final policy is run for one episode of its own task from a start that no
training run used (`ddpg.training.run_config.fresh_start_seed`), and its pre-activation z
is computed, in inference mode, on every state of that episode.
"""
from __future__ import annotations

import dataclasses
import inspect

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ddpg.agents import networks
from ddpg.agents.config import DDPGConfig
from ddpg.book import measures
from ddpg.book.tables import agree
from ddpg.experiments.loading import Policy, load_policies
from ddpg.experiments.registry import Registry
from ddpg.training.run_config import fresh_start_seed
from tasks import cartpole_dm


# The agents' Adam keeps optax's default epsilon: a gradient far below it moves a weight by
# far less than the learning rate, one well above it by about the learning rate.
ADAM_EPS = inspect.signature(optax.adam).parameters["eps"].default


@dataclasses.dataclass(frozen=True)
class Saturation:
    """One final actor over the states of one episode of its task."""

    trial: int
    median_abs_z: float  # median over steps of |z|, the tanh's input
    zero_share: float    # share of steps whose tanh'(z) is exactly zero in float32
    steps: int
    pinned: bool         # the episode at full force one way, by `measures.pinned`'s rule

    @property
    def frozen(self) -> bool:
        """The gradient through the tanh is zero on every step of the episode."""
        return self.zero_share == 1.0


def tanh_gradient(z) -> np.ndarray:
    """d tanh(z) / dz as training computes it (JAX, float32): exactly 0 where tanh(z)
    rounds to +-1."""
    z = jnp.asarray(z, jnp.float32)
    return np.asarray(jax.vmap(jax.grad(jnp.tanh))(z.reshape(-1))).reshape(z.shape)


def flat_from(high: float = 20.0, points: int = 200_001) -> float:
    """The smallest z >= 0 (on a grid of `points` over [0, high]) at which `tanh_gradient`
    is exactly zero on this backend: where the tanh's flat tails begin in float32."""
    z = np.linspace(0.0, high, points, dtype=np.float32)
    zero = tanh_gradient(z) == 0.0
    if not zero.any():
        raise ValueError(f"high: tanh's gradient is nowhere zero up to {high!r}; use a larger bound")
    return float(z[np.argmax(zero)])


def episode_observations(policy: Policy, seed: int) -> np.ndarray:
    """The observations of one episode of `policy` on its own task, (steps, obs)."""
    return cartpole_dm.episode_observations(policy.experiment.task, policy, seed)


def preactivations(policy: Policy, observations: np.ndarray) -> np.ndarray:
    """The actor's final pre-activation z at each observation, (steps, action_size)."""
    config = policy.experiment.agent
    if not isinstance(config, DDPGConfig):
        raise ValueError(f"agent: saturation needs a DDPG actor (tanh output), got "
                         f"{type(config).__name__} for experiment {policy.experiment.name!r}")
    actor = policy.state.actor
    action_size = actor.params["action"]["b"].shape[-1]
    net = networks.make_actor(config.actor_hidden, action_size, config.batch_norm,
                              config.actor_final_init, squash=False)
    z, _ = net.apply(actor.params, actor.state, jnp.asarray(observations), False)
    return np.asarray(z)


def measure(policy: Policy, seed: int) -> Saturation:
    """`policy`'s saturation over one episode of its task from `seed`'s start."""
    z = preactivations(policy, episode_observations(policy, seed))
    zero = (tanh_gradient(z) == 0.0).all(axis=-1)  # every action dimension is stuck
    pinned = measures.one_way_share(np.tanh(z[:, 0])) >= measures.PINNED
    return Saturation(policy.trial, float(np.median(np.abs(z))), float(zero.mean()), len(z),
                      bool(pinned))


def saturations(name: str, profile: str, registry: Registry | None = None) -> dict[int, Saturation]:
    """Trial -> its final actor's saturation, for every stored trial of the experiment."""
    return {t: measure(policy, fresh_start_seed(t))
            for t, policy in load_policies(name, profile, registry=registry).items()}


def _pinned_and_frozen(trials: dict[int, Saturation]) -> tuple[int, int, int]:
    """(trials, pinned on their episode, pinned and frozen) of one setting."""
    found = list(trials.values())
    return (len(found), sum(s.pinned for s in found),
            sum(s.pinned and s.frozen for s in found))


def table_rows(by_name: dict[str, dict[int, Saturation]]) -> list[dict[str, str]]:
    """One row per setting: its trials pinned on their episode, the median over trials of
    the median |z|, the trials frozen (zero gradient on every step), and the share of all
    its steps with a zero gradient."""
    rows = []
    for name, trials in by_name.items():
        found = list(trials.values())
        n, pinned, _ = _pinned_and_frozen(trials)
        rows.append({
            "setting": name,
            "pinned on the episode": f"{pinned} of {n}",
            "median |z|": f"{np.median([s.median_abs_z for s in found]):.1f}",
            "frozen (tanh' = 0 on every step)": f"{sum(s.frozen for s in found)} of {n}",
            "steps with tanh' = 0": f"{np.mean([s.zero_share for s in found]):.0%}",
        })
    return rows


def frozen_sentence(by_name: dict[str, dict[int, Saturation]]) -> str:
    """Pooled over the settings: how many of the actors pinned on their episode are frozen,
    on what share of their steps the others, and those not pinned, have a zero gradient,
    and how many of those not pinned are frozen all the same."""
    found = [s for trials in by_name.values() for s in trials.values()]
    pinned = [s for s in found if s.pinned]
    free = [s for s in found if not s.pinned]
    if pinned:
        frozen = sum(s.frozen for s in pinned)
        # Opening on "Of": a sentence that opens on a numeral reads as the end of the last.
        parts = [f"Of the {len(pinned)} final actors pinned on their episode, {frozen} "
                 f"{agree(frozen, 'has', 'have')} a gradient through the tanh that is "
                 "exactly zero on every step of it"]
        thawed = [s.zero_share for s in pinned if not s.frozen]
        if thawed:
            parts.append(f"The other one has it on {thawed[0]:.0%} of its steps"
                         if len(thawed) == 1 else
                         f"The other {len(thawed)} have it on a median of "
                         f"{np.median(thawed):.0%} of their steps")
    else:
        parts = [f"None of the {len(found)} final actors is pinned on its episode"]
    if free:
        frozen_free = sum(s.frozen for s in free)
        parts.append(f"The {len(free)} not pinned have it on a median of "
                     f"{np.median([s.zero_share for s in free]):.0%} of theirs"
                     + (f"; {frozen_free} of them on every step, saturated both ways and "
                        "switching from rail to rail" if frozen_free else ""))
    return ". ".join(parts) + "."


def pinned_frozen_sentence(by_name: dict[str, dict[int, Saturation]]) -> str:
    """Per setting, how many final actors are pinned on their episode and how many of
    those are frozen, as a sentence; and, where some pinned actor is not frozen, that a
    zero gradient is not what holds it."""
    counts = []
    for name, trials in by_name.items():
        n, pinned, frozen = _pinned_and_frozen(trials)
        counts.append(f"{name}, {pinned} and {frozen} of {n}")
    text = ("Pinned on a fresh episode, and of those frozen (a zero gradient through the tanh "
            "on every step): " + "; ".join(counts) + ".")
    if any(s.pinned and not s.frozen for trials in by_name.values() for s in trials.values()):
        text += (" A pinned actor that is not frozen has a nonzero gradient through its tanh, "
                 "so its tanh alone does not hold it at the rail: what reaches its weights is "
                 "that gradient times the critic's slope dQ/da, and a product far below "
                 f"Adam's epsilon, {ADAM_EPS:g}, moves them little.")
    return text
