"""Running a declared analysis (`ddpg.experiments.analyses`) and storing its result,
checksummed, under results/analysis/NAME/; asking a trained critic (`critic_values`);
and exploring as a warm-up does, learning nothing (`explore_without_learning`)."""
from __future__ import annotations

import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from ddpg.agents import networks, replay
from ddpg.agents.config import DDPGConfig
from ddpg.experiments import manifest as manifest_lib, store
from ddpg.experiments.analyses import Analysis, CriticRanking, ExplorationReach
from ddpg.training import outputs
from tasks import objective

RESULT = "result.npz"


def results_folder(name: str) -> Path:
    return store.results_root() / "analysis" / name


def load(analysis) -> dict | None:
    """The stored result of exactly this analysis, or None (missing, incomplete, stale)."""
    folder = results_folder(analysis.name)
    manifest = store.read_json(folder / "manifest.json") or {}
    if manifest.get("status") != "complete" or manifest.get("config_hash") != analysis.config_hash:
        return None
    store.verify(folder, manifest, analysis.command)
    arrays = store.read_npz(folder, RESULT, analysis.command)
    return {"analysis": analysis, "manifest": manifest, **arrays}


def run(analysis, show_progress: bool = True) -> dict:
    """Run a resolved analysis of either kind and store its result atomically (a temporary
    folder renamed into place: an interrupted run leaves nothing that looks complete)."""
    if isinstance(analysis, CriticRanking):
        return run_critic_ranking(analysis, show_progress)
    if isinstance(analysis, ExplorationReach):
        return run_exploration_reach(analysis, show_progress)
    return run_reward_objective(analysis, show_progress)


def run_critic_ranking(analysis: CriticRanking, show_progress: bool = True) -> dict:
    """Train the analysis's trials for its steps (the experiment's own config, the critic
    kept in memory), then ask each trial's critic about the states of one fresh episode
    of its actor (`ddpg.experiments.analyses.CriticRanking`)."""
    import jax
    from tqdm.auto import tqdm

    from ddpg.training.mjx_loop import train_mjx
    from ddpg.training.dm_control_loop import greedy_action
    from ddpg.training.run_config import fresh_start_seed
    from ddpg.training.train import make_agent
    from tasks.cartpole_dm import episode_observations
    from tasks.cartpole_mjx import CartPoleMJX

    started, wall_start = manifest_lib.now(), time.time()
    experiment = analysis.experiment
    agent = make_agent(experiment.agent, experiment.task)
    with tqdm(total=analysis.steps, unit="step", disable=not show_progress,
              desc=f"analysis {analysis.name} [{len(analysis.trials)} seeds]") as bar:
        trained = train_mjx(agent, CartPoleMJX(experiment.task), experiment.run,
                            progress=bar.update)
    wall_train = time.time() - wall_start
    act = greedy_action(agent)
    found = {"action": [], "q_actor": [], "q_grid": [], "alive": []}
    for i, trial in enumerate(analysis.trials):
        state = jax.tree_util.tree_map(lambda x: x[i], trained.final_state)
        observations = episode_observations(
            experiment.task, lambda obs: np.asarray(act(state, np.asarray(obs, np.float32))),
            fresh_start_seed(trial))
        values = critic_values(experiment.agent, state, observations,
                                              analysis.grid)
        for key, value in zip(found, values):
            found[key].append(value)
    arrays = {"trials": np.asarray(analysis.trials), "grid": analysis.grid,
              "eval_steps": trained.arrays()["eval_steps"],
              "test_returns": trained.arrays()["test_returns"],
              "hidden_sizes": np.asarray(experiment.agent.critic_hidden),
              **{key: np.stack(value) for key, value in found.items()}}
    info = {"analysis": analysis.name, "config_hash": analysis.config_hash,
            "config": analysis.config_dict(), "training_wall_time_s": round(wall_train, 1),
            **manifest_lib.run_record(analysis.command, started, time.time() - wall_start)}
    _write(results_folder(analysis.name), arrays, info)
    return load(analysis)


def run_reward_objective(analysis: Analysis, show_progress: bool = True) -> dict:
    """Search every setting, then store the result."""
    from tqdm.auto import tqdm

    started, wall_start = manifest_lib.now(), time.time()
    settings = analysis.settings()
    n_r, n_g = len(analysis.rewards), len(analysis.discounts)
    shape = (len(analysis.control_timesteps), n_r, n_g, len(objective.CLASSES))
    arrays = {"returns": np.full(shape, np.nan), "capture_step": np.full(shape, -1, np.int32),
              "hanging_still": np.full(shape[:3], np.nan)}
    total = len(analysis.control_timesteps) * len(objective.CLASSES) * analysis.search.iterations
    with tqdm(total=total, disable=not show_progress, desc=f"analysis {analysis.name}") as bar:
        for d, step in enumerate(analysis.control_timesteps):
            task = analysis.task(step)
            horizon = task.episode_length
            states = np.zeros((n_r, n_g, len(objective.CLASSES), horizon, 4), np.float32)
            actions = np.zeros((n_r, n_g, len(objective.CLASSES), horizon), np.float32)
            history = np.full((n_r, n_g, len(objective.CLASSES), analysis.search.iterations), np.nan)
            for c, klass in enumerate(objective.CLASSES):
                found = objective.search_class(task, klass, settings, analysis.search,
                                               seed=analysis.seed + 1000 * d + c,
                                               progress=lambda i, n: bar.update(1))
                for i, res in enumerate(found):
                    r, g = divmod(i, n_g)
                    arrays["returns"][d, r, g, c] = res["return"]
                    arrays["capture_step"][d, r, g, c] = res["capture_step"]
                    states[r, g, c] = res["states"]
                    actions[r, g, c] = res["actions"]
                    history[r, g, c] = res["history"]
            for i, value in enumerate(objective.hanging_still_returns(task, settings)):
                r, g = divmod(i, n_g)
                arrays["hanging_still"][d, r, g] = value
            arrays[f"states_{d}"], arrays[f"actions_{d}"], arrays[f"history_{d}"] = states, actions, history
    info = {"analysis": analysis.name, "config_hash": analysis.config_hash,
            "config": analysis.config_dict(),
            **manifest_lib.run_record(analysis.command, started, time.time() - wall_start)}
    _write(results_folder(analysis.name), arrays, info)
    return load(analysis)


def explore_without_learning(agent_config, task, trials, steps: int,
                             chunk_steps: int) -> dict[str, np.ndarray]:
    """Run `steps` steps of each trial's training exactly as `ddpg.training.mjx_loop`
    does (the same keys, the same compiled chunk of `chunk_steps` steps, the same resets;
    a chunk of another length compiles to other code, whose rounding the chaotic pole
    amplifies), with a warm-up at least as long, so that nothing is learned: the replay memory then holds what the warm-up's
    exploration found. Per trial and episode, (trials, episodes): the return, the control
    steps in the reward's band (rewarded steps: reward > 0), and the pole's closest
    approach to upright (the least |s1| and the best cos s1 over the episode)."""
    from ddpg.training.mjx_loop import make_functions
    from ddpg.training.run_config import RunConfig
    from ddpg.training.seed_layout import seed_keys, seed_layout
    from ddpg.training.train import make_agent
    from tasks.cartpole_mjx import CartPoleMJX

    if agent_config.warmup_steps < steps:
        raise ValueError(f"explore_without_learning: warmup_steps ({agent_config.warmup_steps})"
                         f" must cover the {steps} steps measured, or the agent would learn")
    agent = make_agent(agent_config, task)
    if steps % chunk_steps:
        raise ValueError(f"explore_without_learning: {steps} steps are not whole chunks of "
                         f"{chunk_steps}")
    run = RunConfig(total_steps=steps, seeds=tuple(trials), eval_every=chunk_steps,
                    eval_episodes=1)
    layout = seed_layout(len(trials))
    init, chunk, _ = make_functions(agent, CartPoleMJX(task), run, layout)
    keys = layout.to_devices(np.stack([np.asarray(seed_keys(t)) for t in trials]))
    carry, returns = init(keys[:, :, 0], keys[:, :, 1]), []
    for i in range(steps // chunk_steps):
        carry, (chunk_returns, _) = chunk(carry, jnp.int32(i * chunk_steps))
        returns.append(layout.to_seeds(chunk_returns))  # (trials, episodes of the chunk)
    memory = layout.to_seeds(replay.transitions(carry.agent.replay))  # (trials, capacity, ...)
    returns = np.concatenate(returns, axis=1)           # (trials, episodes)
    episodes = steps // task.episode_length
    shape = (len(trials), episodes, task.episode_length)
    angle = np.abs(memory.next_obs[:, :steps, 1]).reshape(shape)  # s1 after each step
    reward = memory.reward[:, :steps].reshape(shape)
    return {"returns": returns, "band_steps": (reward > 0).sum(-1).astype(np.int32),
            "least_angle": angle.min(-1), "best_cos": np.cos(angle).max(-1)}


def run_exploration_reach(analysis: ExplorationReach, show_progress: bool = True) -> dict:
    """Each exploration's episodes from the task's start, with no learning (see
    `explore_without_learning`): the experiment's own for its whole warm-up, each other
    for the analysis's episodes; stored as arrays ``<exploration>_<measure>``."""
    from tqdm.auto import tqdm

    started, wall_start = manifest_lib.now(), time.time()
    task = analysis.experiment.task
    arrays = {"trials": np.asarray(analysis.trials), "explorations": np.asarray(analysis.names)}
    with tqdm(total=sum(analysis.steps(n) for n in analysis.names), unit="step",
              disable=not show_progress,
              desc=f"analysis {analysis.name} [{len(analysis.trials)} seeds]") as bar:
        for name in analysis.names:
            found = explore_without_learning(analysis.agent(name), task, analysis.trials,
                                             analysis.steps(name), analysis.chunk_steps)
            arrays.update({f"{name}_{key}": value for key, value in found.items()})
            bar.update(analysis.steps(name))
    info = {"analysis": analysis.name, "config_hash": analysis.config_hash,
            "config": analysis.config_dict(),
            **manifest_lib.run_record(analysis.command, started, time.time() - wall_start)}
    _write(results_folder(analysis.name), arrays, info)
    return load(analysis)


def _write(folder: Path, arrays: dict, manifest: dict) -> None:
    outputs.write_checksummed_folder(
        folder, {RESULT: lambda p: np.savez_compressed(p, **arrays)}, manifest)


def critic_values(config: DDPGConfig, state, observations: np.ndarray,
                  grid: np.ndarray) -> tuple[np.ndarray, ...]:
    """For one agent state at each observation, (steps, ...): the actor's action, the
    critic's Q at it, and the critic's Q at every action of `grid`; and, per hidden layer
    of the critic, how many of its units are alive (a ReLU output above zero) at some
    (observation, action of the grid); inference mode throughout."""
    action_size = state.actor.params["action"]["b"].shape[-1]
    if action_size != 1:
        raise ValueError(f"critic_values: the grid is over one action dimension, the actor "
                         f"has {action_size}")
    actor = networks.make_actor(config.actor_hidden, action_size, config.batch_norm,
                                config.actor_final_init)
    critic = networks.make_critic(config.critic_hidden, config.batch_norm,
                                  config.critic_final_init, config.critic_action_layer,
                                  activation=config.critic_activation)
    obs = jnp.asarray(observations, jnp.float32)
    action, _ = actor.apply(state.actor.params, state.actor.state, obs, False)
    q_actor, _ = critic.apply(state.critic.params, state.critic.state, obs, action, False)
    steps, points = len(obs), len(grid)
    grid_obs = jnp.repeat(obs, points, axis=0)
    grid_actions = jnp.tile(jnp.asarray(grid)[:, None], (steps, 1))
    q_grid, _ = critic.apply(state.critic.params, state.critic.state, grid_obs, grid_actions,
                             False)
    layers = networks.make_critic(config.critic_hidden, config.batch_norm,
                                  config.critic_final_init, config.critic_action_layer,
                                  hidden_outputs=True, activation=config.critic_activation)
    hidden, _ = layers.apply(state.critic.params, state.critic.state, grid_obs, grid_actions,
                             False)
    alive = np.array([int((np.asarray(h) > 0).any(axis=0).sum()) for h in hidden])
    return (np.asarray(action)[:, 0], np.asarray(q_actor),
            np.asarray(q_grid).reshape(steps, points), alive)
