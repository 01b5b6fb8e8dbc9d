"""What a reward asks of the pole: the best returns of swinging up and of staying down.

A reward, a discount gamma and a control step define the objective a learner maximises,
J = sum_t gamma^t r_t over one episode from the hanging start. Whether its optimum swings
the pole up is a property of the task, not of any learner, and this module measures it
without learning: the cross-entropy method (CEM) searches force sequences on the MJX twin,
a population of whole episodes stepped side by side, in two classes of policy:

- ``swing_up``: forces from knots for the first seconds; once the pole comes within
  `CAPTURE_ANGLE` of upright, a linear feedback (LQR of the twin linearised at upright)
  takes over for the rest of the episode. A sample counts only if the pole stays within
  `HOLD_ANGLE` from then on and is upright at the end.
- ``never_up``: forces from knots over the whole episode; a sample counts only if the
  pole never comes within `CAPTURE_ANGLE` of upright (hanging still is one such policy,
  and the search starts from it).

Every return found is one a policy attains, so the best of each class is a lower bound
on that class's optimum: where the swing-up's bound is the higher, the objective does ask
for a swing-up; where it is lower, a better swing-up might still exist (the search's
width is what makes that unlikely, not a proof).

The rollouts do not depend on the reward: one population is stepped for every setting of
a control step and class at once, and each setting scores its own block.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from tasks.cartpole_mjx import CartPoleMJX
from tasks.config import TaskConfig
from tasks.rewards import make_reward

CLASSES = ("swing_up", "never_up")
CAPTURE_ANGLE = 0.5   # rad from upright: where the balancing feedback takes over
HOLD_ANGLE = 0.8      # rad: a captured pole must stay within this to count as held
FAILED = -1e6         # score of a sample outside its class (plus a shaping term)


@dataclasses.dataclass(frozen=True)
class Setting:
    """One objective: a reward with its parameters and a discount per control step."""

    reward: str
    params: Mapping[str, float]
    discount: float

    @property
    def label(self) -> str:
        params = ", ".join(f"{k} {v:g}" for k, v in sorted(self.params.items()))
        return f"{self.reward}" + (f" ({params})" if params else "") + f", gamma {self.discount:g}"


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """The cross-entropy method's settings (per setting and class).

    Attributes:
      knots: force values per sequence; linearly interpolated between knot times.
      swing_up_seconds: the knots of a swing-up span this much of the episode.
      population: sequences drawn per setting and iteration (the current mean and the
        best so far are always among them).
      elites: the best sequences the next distribution is fitted to.
      iterations: CEM iterations per setting (after the shared search for a first
        swing-up).
      feasibility_iterations: iterations of the shared search for sequences that swing up
        and are held (the swing-up class's starting point for every setting).
      initial_std: the sampling spread of a fresh search; refinements start at half of it.
      smoothing: weight of the new fit in each update of the mean and spread.
      min_std: the spread never falls below this (keeps the search alive).
    """

    knots: int = 25
    swing_up_seconds: float = 5.0
    population: int = 96
    elites: int = 12
    iterations: int = 20
    feasibility_iterations: int = 20
    initial_std: float = 0.8
    smoothing: float = 0.7
    min_std: float = 0.05


def lqr_gain(env: CartPoleMJX, state_cost=(1.0, 10.0, 0.1, 0.1), action_cost=0.1) -> np.ndarray:
    """The discrete-time LQR gain K (a = -K s, s the thesis's state) of the twin
    linearised at upright, at its control step: the balancing feedback of `swing_up`."""

    def step(x, u):
        state = env.from_qpos_qvel(x[:2], x[2:])
        next_state, _, _, _ = env.step(state, u)
        return jnp.concatenate([next_state.data.qpos, next_state.data.qvel])

    x0, u0 = jnp.zeros(4, jnp.float32), jnp.zeros(1, jnp.float32)
    # Compiled: run eagerly, the MJX step's many small operations took about 2 minutes here.
    a, b = (np.asarray(m, np.float64) for m in jax.jit(jax.jacfwd(step, (0, 1)))(x0, u0))
    q, r = np.diag(state_cost), np.array([[action_cost]])
    p = q.copy()
    for _ in range(5000):  # Riccati iteration to its fixed point
        k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
        p_next = q + a.T @ p @ (a - b @ k)
        if np.max(np.abs(p_next - p)) < 1e-10 * np.max(np.abs(p)):
            p = p_next
            break
        p = p_next
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)[0]


def knot_schedule(knots, horizon: int, control_timestep: float, span_seconds: float):
    """Forces (..., horizon) from knot values (..., K) at times 0, span/(K-1), ..., span,
    linearly interpolated; after the span the force is 0."""
    times = jnp.arange(horizon) * control_timestep
    knot_times = jnp.linspace(0.0, span_seconds, knots.shape[-1])
    forces = jax.vmap(lambda k: jnp.interp(times, knot_times, k))(
        knots.reshape(-1, knots.shape[-1])).reshape(knots.shape[:-1] + (horizon,))
    return jnp.where(times <= span_seconds, forces, 0.0)


def make_rollout(env: CartPoleMJX, klass: str, gain: np.ndarray, span_seconds: float):
    """rollout(knots (B, K)) -> (states (B, H, 4), actions (B, H, 1), feasible (B,),
    shaping (B,)), H the episode length; spread over the devices."""
    if klass not in CLASSES:
        raise ValueError(f"klass: unknown {klass!r}; allowed: {', '.join(CLASSES)}")
    horizon, dt = env.episode_length, env.config.control_timestep
    gain = jnp.asarray(gain, jnp.float32)
    start = env.from_qpos_qvel(jnp.array([0.0, math.pi]), jnp.zeros(2))

    def one(forces):
        def body(carry, u):
            state, engaged = carry
            s = env.state(state)
            engaged = engaged | ((klass == "swing_up") & (jnp.abs(s[1]) < CAPTURE_ANGLE))
            feedback = jnp.clip(-gain @ s, -1.0, 1.0)
            a = jnp.where(engaged, feedback, jnp.clip(u, -1.0, 1.0)).reshape(1)
            state, _, _, _ = env.step(state, a)
            return (state, engaged), (env.state(state), a, engaged)

        _, (states, actions, engaged) = jax.lax.scan(body, (start, jnp.bool_(False)), forces)
        angle = jnp.abs(states[:, 1])
        height = jnp.max(jnp.cos(states[:, 1]))
        if klass == "swing_up":
            held = engaged[-1] & jnp.all(jnp.where(engaged, angle < HOLD_ANGLE, True)) \
                & (angle[-1] < 0.1)
            # Unheld samples are ranked by how high the pole got and how long it was held.
            return states, actions, held, height + jnp.mean(engaged & (angle < HOLD_ANGLE))
        return states, actions, jnp.min(angle) >= CAPTURE_ANGLE, -height

    def batch(knots):
        forces = knot_schedule(knots, horizon, dt, span_seconds)
        return jax.vmap(one)(forces)

    devices = jax.local_devices()
    pmapped = jax.pmap(batch, devices=devices)

    def rollout(knots):
        knots = jnp.asarray(knots, jnp.float32)
        n = len(devices)
        if knots.shape[0] % n:
            raise ValueError(f"population: {knots.shape[0]} sequences do not split over "
                             f"{n} devices")
        out = pmapped(knots.reshape((n, -1) + knots.shape[1:]))
        return jax.tree_util.tree_map(lambda x: np.asarray(x).reshape((-1,) + x.shape[2:]), out)

    return rollout


def discounted_returns(states, actions, setting: Setting) -> np.ndarray:
    """sum_t gamma^t r_t of each sequence (the reward after each control step)."""
    rewards = np.asarray(make_reward(setting.reward, setting.params)(
        np.asarray(states, np.float64), np.asarray(actions, np.float64)))
    weights = setting.discount ** np.arange(rewards.shape[-1])
    return rewards @ weights


def _cem_update(mean, std, samples, scores, search: SearchConfig):
    elite = samples[np.argsort(scores)[::-1][:search.elites]]
    mean = search.smoothing * elite.mean(0) + (1 - search.smoothing) * mean
    std = np.maximum(search.smoothing * elite.std(0) + (1 - search.smoothing) * std, search.min_std)
    return mean, std


def _feasibility_search(rollout, search: SearchConfig, rng, klass: str):
    """A first sequence inside the class, shared by every setting's search."""
    mean = np.zeros(search.knots)
    if klass == "never_up":
        return mean  # hanging still never comes up
    std = np.full(search.knots, search.initial_std)
    best, best_score = mean, -np.inf
    for _ in range(search.feasibility_iterations):
        samples = np.clip(mean + std * rng.standard_normal((search.population, search.knots)), -1, 1)
        samples[0] = best
        _, _, feasible, shaping = rollout(samples)
        # Held sequences first, the earliest-held best; then the highest swings.
        scores = np.where(feasible, 10.0 + shaping, shaping)
        if scores.max() > best_score:
            best, best_score = samples[np.argmax(scores)], scores.max()
        mean, std = _cem_update(mean, std, samples, scores, search)
    return best


def search_class(task: TaskConfig, klass: str, settings: Sequence[Setting],
                 search: SearchConfig, seed: int = 0, progress=None) -> list[dict]:
    """The best sequence of `klass` for each setting, with its return and trajectory.

    Returns one dict per setting: ``return`` (the best discounted return found, or nan
    when no sample of the class was found), ``knots``, ``states`` (H, 4), ``actions`` (H,),
    ``capture_step`` (the first step within the capture angle, or -1) and ``history``
    (the best return after each iteration)."""
    env = CartPoleMJX(task)
    gain = lqr_gain(env)
    span = search.swing_up_seconds if klass == "swing_up" else task.episode_length * task.control_timestep
    rollout = make_rollout(env, klass, gain, span)
    rng = np.random.default_rng(seed)
    start = _feasibility_search(rollout, search, rng, klass)
    std0 = search.initial_std / (2.0 if klass == "swing_up" else 1.0)
    n, p, k = len(settings), search.population, search.knots
    means = np.tile(start, (n, 1))
    stds = np.full((n, k), std0)
    best = [dict(score=-np.inf, knots=start, feasible=False) for _ in settings]
    histories = [[] for _ in settings]
    for iteration in range(search.iterations):
        samples = np.clip(means[:, None] + stds[:, None] * rng.standard_normal((n, p, k)), -1, 1)
        samples[:, 0] = means
        for i in range(n):
            samples[i, 1] = best[i]["knots"]
        states, actions, feasible, shaping = rollout(samples.reshape(n * p, k))
        states, actions = states.reshape(n, p, *states.shape[1:]), actions.reshape(n, p, -1)
        feasible, shaping = feasible.reshape(n, p), shaping.reshape(n, p)
        for i, setting in enumerate(settings):
            returns = discounted_returns(states[i], actions[i, :, :, None], setting)
            scores = np.where(feasible[i], returns, FAILED + shaping[i])
            j = int(np.argmax(scores))
            if scores[j] > best[i]["score"]:
                best[i] = dict(score=float(scores[j]), knots=samples[i, j], states=states[i, j],
                               actions=actions[i, j], feasible=bool(feasible[i, j]))
            histories[i].append(best[i]["score"] if best[i]["feasible"] else np.nan)
            means[i], stds[i] = _cem_update(means[i], stds[i], samples[i], scores, search)
        if progress is not None:
            progress(iteration + 1, search.iterations)
    results = []
    for b, history in zip(best, histories):
        feasible = b["feasible"]
        angle = np.abs(b["states"][:, 1])
        captured = np.flatnonzero(angle < CAPTURE_ANGLE) if klass == "swing_up" else []
        results.append({"return": b["score"] if feasible else float("nan"),
                        "knots": np.asarray(b["knots"], np.float32),
                        "states": np.asarray(b["states"], np.float32),
                        "actions": np.asarray(b["actions"], np.float32),
                        "capture_step": int(captured[0]) if len(captured) else -1,
                        "history": np.asarray(history, np.float64)})
    return results


def hanging_still_returns(task: TaskConfig, settings: Sequence[Setting]) -> list[float]:
    """The return of never pushing (a = 0) from the exact hanging start, per setting
    (one rollout serves them all)."""
    env = CartPoleMJX(task)
    rollout = make_rollout(env, "never_up", np.zeros(4), task.episode_length * task.control_timestep)
    n = len(jax.local_devices())
    states, actions, _, _ = rollout(np.zeros((n, 2)))
    return [float(discounted_returns(states[0], actions[0], s)) for s in settings]
