"""Training throughput after the warm-up: environment step + one update per step.

Table 4.1's DDPG on the thesis's task (handcrafted swing-up, 4-d state), measured in one
run for: the host loop on dm_control; the fast path (MJX, one compiled scan) with one
seed; the fast path with 10 seeds over every core (seed-steps per second; also, for
comparison, vmapped within each device, and the old layout, all vmapped on one device);
and, when installed, the peer, stable-baselines3's DDPG with the same networks, batch and
update ratio on the same dm_control task. Prints each figure, its ratio to the peer, the
fraction of the FLOP bound (a large float32 matmul measured in the same run), what one
update's large matrix products take alone at their shapes (a ceiling for one seed), one
MJX step with and without the early-exit line search, peak memory and an estimate of the
full profile's wall time; records them in benchmarks/results/throughput_<platform>_<model>.json
(each processor model its own record).

    python benchmarks/throughput.py [--steps 2000] [--seeds 10] [--skip-peer]
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ddpg.agents.config import DDPGConfig
from ddpg.agents.ddpg import make_ddpg
from ddpg.experiments import manifest, throughput
from ddpg.experiments.registry import load_registry
from ddpg.experiments.store import write_json_atomic
from ddpg.training.dm_control_loop import train_dm_control
from ddpg.training.mjx_loop import make_functions
from ddpg.training.run_config import RunConfig
from ddpg.training.seed_layout import seed_keys, seed_layout
from tasks.cartpole_mjx import CartPoleMJX
from tasks.config import TaskConfig

HERE = Path(__file__).resolve().parent
TASK = TaskConfig()  # handcrafted reward, swing-up start, thesis state, 1000-step episodes
# Warm-up 0: every measured step updates (learning starts once a batch is stored).
CONFIG = DDPGConfig(warmup_steps=0)


def update_flops(config: DDPGConfig, obs_size: int = 4, action_size: int = 1) -> float:
    """Multiply-adds x 2 of one DDPG update, counting passes of whole networks: the
    targets (actor and critic forward), the critic step (forward, then the weight and
    input gradients: 3 passes), the actor step (actor forward, critic forward, the
    critic's input gradient only, the actor's weight and input gradients: 2 + 3 passes)."""
    a1, a2 = config.actor_hidden
    c1, c2 = config.critic_hidden
    actor = obs_size * a1 + a1 * a2 + a2 * action_size
    action_in = (action_size if config.critic_action_layer == 0 else 0,
                 action_size if config.critic_action_layer == 1 else 0)
    critic = (obs_size + action_in[0]) * c1 + (c1 + action_in[1]) * c2 + c2
    passes = 4 * actor + 6 * critic
    return 2 * config.batch_size * passes


def best_seconds(f, rounds: int = 3) -> float:
    """The fastest of `rounds` calls of f (which blocks until its result is ready): this
    machine's speed drifts from minute to minute, and the best round is the one least
    slowed by whatever else ran."""
    best = math.inf
    for _ in range(rounds):
        start = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - start)
    return best


def matmul_gflops(n: int = 2048, rounds: int = 10) -> float:
    x = jnp.ones((n, n), jnp.float32)
    f = jax.jit(lambda a: a @ a)
    f(x).block_until_ready()
    return 2 * n**3 / best_seconds(lambda: f(x).block_until_ready(), rounds) / 1e9


def update_products(config: DDPGConfig, obs_size: int = 4, action_size: int = 1):
    """The (m, k, n) of the update's large matrix products (those through the
    hidden_0 -> hidden_1 layers; the others are 4 or 1 wide), as `update_flops` counts
    them: forward through actor_target, critic_target, critic, actor and the updated
    critic; the critic step's weight and input gradients; the actor step's critic input
    gradient and the actor's weight and input gradients."""
    b, (a1, a2), (c1, c2) = config.batch_size, config.actor_hidden, config.critic_hidden
    c_in = c1 + (action_size if config.critic_action_layer == 1 else 0)
    actor_fwd, critic_fwd = (b, a1, a2), (b, c_in, c2)
    return [actor_fwd, critic_fwd, critic_fwd, actor_fwd, critic_fwd,
            (c_in, b, c2), (b, c2, c_in),      # critic step: dW, dx
            (b, c2, c_in),                     # actor step: the critic's input gradient
            (a1, b, a2), (b, a2, a1)]          # actor step: dW, dx


def products_seconds(shapes, repeats: int = 2000) -> float:
    """Seconds per update for the products alone, one after another as in an update
    (each waits on the last), compiled as one scan: what XLA's CPU kernels take at these
    shapes before any other work of the update."""
    operands = [(jnp.full((m, k), 1e-3, jnp.float32), jnp.full((k, n), 1e-3, jnp.float32))
                for m, k, n in shapes]

    def body(carry, _):
        for a, w in operands:
            carry = (a + carry) @ w
            carry = carry[0, 0] * 1e-30  # a scalar that makes the next product wait
        return carry, None

    f = jax.jit(lambda: jax.lax.scan(body, jnp.float32(0), None, length=repeats)[0])
    f().block_until_ready()
    return best_seconds(lambda: f().block_until_ready()) / repeats


def env_step_seconds(steps: int = 2000, rounds: int = 7) -> dict[str, float]:
    """Seconds per MJX step along an exploring trajectory (OU noise at Table 4.1's
    settings, amplified so that the cart meets the rails and the solver works), with
    MJX's own line search and with the early exit. The two alternate, round after round,
    and each keeps its best round: this machine's speed drifts by tens of percent within
    a minute, and alternating keeps the drift out of the comparison."""
    from ddpg.agents import noise

    programs = {}
    for name, fast in (("mjx_linesearch", False), ("early_exit", True)):
        env = CartPoleMJX(TASK, fast_linesearch=fast)

        def body(carry, _, env=env):
            state, m, key = carry
            key, k = jax.random.split(key)
            m = noise.ou_step(m, k, CONFIG.noise_sigma, CONFIG.noise_theta, CONFIG.noise_dt)
            state, obs, _, _ = env.step(state, jnp.clip(3 * m, -1.0, 1.0))
            return (state, m, key), obs[0]

        start_carry = (env.reset(jax.random.PRNGKey(0)), jnp.zeros(1), jax.random.PRNGKey(1))
        f = jax.jit(lambda c, body=body: jax.lax.scan(body, c, None, length=steps)[1])
        f(start_carry).block_until_ready()
        programs[name] = (f, start_carry)
    best = {name: math.inf for name in programs}
    for _ in range(rounds):
        for name, (f, start_carry) in programs.items():
            seconds = best_seconds(lambda: f(start_carry).block_until_ready(), rounds=1)
            best[name] = min(best[name], seconds / steps)
    return best


def fast_path_rate(seeds: int, steps: int, max_devices=None, batching=None,
                   rounds: int = 3) -> tuple[list[float], str]:
    """Seed-steps per second of the compiled chunk, compile excluded, in each of `rounds`
    consecutive chunks of `steps` (every one after the first batch is stored), and the
    layout."""
    env = CartPoleMJX(TASK)
    agent = make_ddpg(CONFIG, env.observation_size)
    run = RunConfig(total_steps=steps, seeds=tuple(range(seeds)), eval_every=steps)
    layout = seed_layout(seeds, max_devices, batching)
    init, chunk, _ = make_functions(agent, env, run, layout)
    keys = layout.to_devices(np.stack([np.asarray(seed_keys(s)) for s in run.seeds]))
    carry = init(keys[:, :, 0], keys[:, :, 1])
    # The first chunk compiles the program with the warm-up's branch and fills past the
    # first batch; the second compiles the one every later chunk runs (`make_functions`).
    for i in range(2):
        carry, out = chunk(carry, jnp.int32(i * steps))
        jax.block_until_ready(out)
    rates = []
    for i in range(2, rounds + 2):
        start = time.perf_counter()
        carry, out = chunk(carry, jnp.int32(i * steps))
        jax.block_until_ready(out)
        rates.append(seeds * steps / (time.perf_counter() - start))
    layout_text = f"{len(layout.devices)} device(s) x {layout.per_device} seed(s), {layout.batching}"
    return rates, layout_text


def host_loop_rate(steps: int) -> float:
    agent = make_ddpg(CONFIG, TASK.observation_size)
    run = RunConfig(total_steps=steps, seeds=(0,), eval_every=steps, eval_episodes=1,
                    backend="dm_control")
    train_dm_control(agent, TASK, RunConfig(total_steps=1000, seeds=(0,), eval_every=1000,
                                            eval_episodes=1, backend="dm_control"))  # compile
    start = time.perf_counter()
    train_dm_control(agent, TASK, run)
    elapsed = time.perf_counter() - start
    # The run also tests the policy twice (one 1000-step episode each); take that out.
    from ddpg.training.dm_control_loop import evaluate_dm, greedy_action

    state, greedy = agent.init(jax.random.PRNGKey(0)), greedy_action(agent)
    evaluate_dm(agent, state, TASK, 1, 0, greedy)
    start = time.perf_counter()
    evaluate_dm(agent, state, TASK, 1, 0, greedy)
    return steps / (elapsed - 2 * (time.perf_counter() - start))


def peer_rate(steps: int) -> float | None:
    """stable-baselines3 DDPG, 400-300, batch 32, one update per step, dm_control task."""
    try:
        import gymnasium as gym
        import torch
        from stable_baselines3 import DDPG
    except ImportError:
        return None
    from tasks.cartpole_dm import make_environment

    class ThesisCartPoleGym(gym.Env):
        def __init__(self):
            self._env = make_environment(TASK, seed=0)
            self.observation_space = gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)
            self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

        def reset(self, seed=None, options=None):
            return self._env.reset().observation, {}

        def step(self, action):
            ts = self._env.step(action)
            return ts.observation, ts.reward, False, ts.last(), {}

    torch.set_num_threads(os.cpu_count() or 1)
    model = DDPG("MlpPolicy", ThesisCartPoleGym(), batch_size=32, learning_starts=32,
                 policy_kwargs={"net_arch": [400, 300]}, train_freq=1, gradient_steps=1,
                 verbose=0, device="cpu")
    model.learn(500)
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per round")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--skip-peer", action="store_true")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.steps % TASK.episode_length:
        parser.error(f"--steps: must be a positive multiple of the episode length "
                     f"({TASK.episode_length}), got {args.steps}")
    started, commit = manifest.now(), manifest.git_commit()

    gflops = matmul_gflops()
    bound = gflops * 1e9 / update_flops(CONFIG)  # updates per second at the matmul rate
    figures, layouts, rounds = {"host_loop_dm_control": host_loop_rate(args.steps)}, {}, {}
    for name, seeds, kwargs in [
            ("fast_path_1_seed", 1, {}),
            (f"fast_path_{args.seeds}_seeds", args.seeds, {}),
            # The other layouts, for comparison: vmapped within each device (what an
            # accelerator gets), and all vmapped on one device (the layout before the
            # seeds were spread over the cores).
            (f"fast_path_{args.seeds}_seeds_vmap_per_device", args.seeds, {"batching": "vmap"}),
            (f"fast_path_{args.seeds}_seeds_vmap_1_device", args.seeds,
             {"max_devices": 1, "batching": "vmap"})]:
        rounds[name], layouts[name] = fast_path_rate(seeds, args.steps, **kwargs)
        figures[name] = max(rounds[name])
    products = update_products(CONFIG)
    products_s = products_seconds(products)
    env_s = env_step_seconds()
    peer = None if args.skip_peer else peer_rate(args.steps)
    if args.skip_peer:
        print("peer: skipped (--skip-peer)")
    elif peer is None:
        print("peer: stable-baselines3 not installed (pip install -e '.[bench]'), skipped")
    else:
        figures["peer_stable_baselines3"] = peer

    registry = load_registry()
    full = [registry.resolve(n, "full") for n in registry.names]
    seed_steps = sum(e.run.total_steps * len(e.run.seeds) for e in full)
    aggregate = figures[f"fast_path_{args.seeds}_seeds"]
    peak_gib = manifest.peak_memory_gib()

    print(f"device: {manifest.device_description()}")
    print(f"matmul: {gflops:.0f} GFLOP/s; one update {update_flops(CONFIG) / 1e6:.0f} MFLOP "
          f"-> bound {bound:.0f} updates/s")
    for name, rate in figures.items():
        ratio = f", {rate / peer:.1f}x the peer" if peer else ""
        layout = f" [{layouts[name]}]" if name in layouts else ""
        spread = (f", rounds {min(rounds[name]):.0f}-{max(rounds[name]):.0f}"
                  if name in rounds else "")
        print(f"{name:>36}: {rate:8.0f} steps/s ({100 * rate / bound:.0f}% of the bound{ratio}"
              f"{spread}){layout}")
    print(f"one update's {len(products)} large products alone, one after another: "
          f"{products_s * 1e6:.0f} us -> one seed can do at most {1 / products_s:.0f} steps/s "
          f"with XLA's kernels at these shapes")
    print(f"one MJX step: {env_s['mjx_linesearch'] * 1e6:.0f} us with MJX's line search, "
          f"{env_s['early_exit'] * 1e6:.0f} us with the early exit")
    print(f"full profile: {seed_steps:,} seed-steps -> about {seed_steps / aggregate / 3600:.1f} h "
          f"at the {args.seeds}-seed rate; peak memory {peak_gib:.2f} GiB")

    device = manifest.device_description()
    record = {"figures_steps_per_s": figures, "fast_path_rounds_steps_per_s": rounds,
              "layouts": layouts, "matmul_gflops": gflops,
              "update_mflop": update_flops(CONFIG) / 1e6, "bound_updates_per_s": bound,
              "update_products": products, "update_products_us": products_s * 1e6,
              "env_step_us": {k: v * 1e6 for k, v in env_s.items()},
              "full_profile_seed_steps": seed_steps,
              "full_profile_estimate_h": seed_steps / aggregate / 3600,
              "peak_memory_gib": peak_gib, "steps": args.steps, "seeds": args.seeds,
              "device": device, "packages": manifest.package_versions(), "git_commit": commit,
              "started": started, "finished": manifest.now(), "command": " ".join(sys.argv)}
    write_json_atomic(throughput.record_path(device), record)  # this processor's own record
    return 0


if __name__ == "__main__":
    sys.exit(main())
