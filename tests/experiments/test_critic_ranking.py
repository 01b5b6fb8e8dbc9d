"""The critic_ranking analysis: its spec's validation, the critic asked on a grid of
actions, dead units, and the sentence the book pastes."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ddpg.agents import networks
from ddpg.agents.networks import Network
from ddpg.book.forensics import dead_critics
from ddpg.experiments import analyses, analysis_run, runner
from ddpg.experiments.loading import ExperimentNotRun, load_analysis
from ddpg.experiments.registry import load_registry
from ddpg.training.train import make_agent

SPEC = {"kind": "critic_ranking", "experiment": "sparse_k4_warmup10k", "steps": 20000,
        "trials": [0, 1], "actions": 5}


def _resolve(**change):
    return analyses.resolve_critic_ranking("x", {**SPEC, **change}, "experiments.yaml", load_registry())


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
            ("overrides", {"critic_width": 3}, "overrides: unknown agent field 'critic_width'"),
            ("overrides", {"critic_activation": "tanh"},
             "overrides: critic_activation: unknown 'tanh'; allowed: relu, leaky_relu"),
            ("colour", 1, "colour: unknown field")]:
        with pytest.raises(ValueError, match=f"analysis 'x': {message}"):
            _resolve(**{field: value})
    # Overrides change the agent, and so the analysis; the rest stays the experiment's.
    leaky = _resolve(overrides={"critic_activation": "leaky_relu"})
    assert leaky.experiment.agent == dataclasses.replace(full.agent, critic_activation="leaky_relu")
    assert leaky.experiment.task == full.task and leaky.config_hash != spec.config_hash


def _state():
    experiment = load_registry().resolve("sparse_k4_warmup10k", "smoke")
    agent = make_agent(experiment.agent, experiment.task)
    return experiment.agent, agent.init(jax.random.PRNGKey(0))


def test_the_critic_is_asked_at_the_actors_action_and_on_the_grid():
    config, state = _state()
    obs = np.asarray(jax.random.normal(jax.random.PRNGKey(1), (7, 4)))
    grid = np.linspace(-1, 1, 5, dtype=np.float32)
    action, q_actor, q_grid, alive = analysis_run.critic_values(config, state, obs, grid)
    assert action.shape == q_actor.shape == (7,) and q_grid.shape == (7, 5)
    critic = networks.make_critic(config.critic_hidden, config.batch_norm,
                                  config.critic_final_init, config.critic_action_layer)
    at_one, _ = critic.apply(state.critic.params, state.critic.state, jnp.asarray(obs),
                             jnp.ones((7, 1)), False)
    np.testing.assert_allclose(q_grid[:, -1], np.asarray(at_one), rtol=1e-5, atol=1e-7)
    assert np.ptp(q_grid, axis=1).min() > 0.0  # a fresh critic depends on the action
    assert 0 < alive[0] <= config.critic_hidden[0] and 0 < alive[1] <= config.critic_hidden[1]
    # Every unit of the layer where the action enters switched off: Q is its final bias.
    # (-1e3 dwarfs every input of the layer, yet leaves float32 steps of about 6e-5 there,
    # fine enough that the leaky critic's dependence on the action below is not rounded
    # away: at -1e6 a step is 0.0625.)
    params = state.critic.params
    dead = dict(params, hidden_1=dict(params["hidden_1"],
                                      b=jnp.full_like(params["hidden_1"]["b"], -1e3)))
    state = state._replace(critic=Network(dead, state.critic.state))
    _, q_actor, q_grid, alive = analysis_run.critic_values(config, state, obs, grid)
    assert alive[1] == 0 and (np.ptp(q_grid, axis=1) == 0.0).all()
    np.testing.assert_array_equal(q_grid[:, 0], np.full(7, params["q"]["b"][0]))
    # The same switched-off layer in a leaky critic still depends on the action.
    leaky = dataclasses.replace(config, critic_activation="leaky_relu")
    _, _, q_grid, alive = analysis_run.critic_values(leaky, state, obs, grid)
    assert alive[1] == 0 and np.ptp(q_grid, axis=1).min() > 0.0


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
    assert found == [dead_critics.Ranking(3, True, (395, 0), 1.0, 0.0, 0.0, 1.0),
                     dead_critics.Ranking(5, False, (400, 120), 0.0, 0.125, 1.0, 0.0)]
    assert dead_critics.table_rows(found, (400, 300))[1] == {
        "trial": "5", "pinned": "no", "live units per hidden layer": "400 of 400 / 120 of 300",
        "steps with Q flat in a": "0%", "median Q(s, pi(s)) - Q(s, 0)": "+0.1250",
        "steps with the actor's rail best": "100%", "steps with a exactly at a rail": "0%"}
    text = dead_critics.dead_sentence(found, (400, 300), 1, 0.03)
    assert text.startswith(
        "Of the 2 critics, 1 has no live unit left where the action enters (300 units), on a "
        "fresh episode of its actor. That is 1 of the 1 whose actor is pinned on it, and 0 of "
        "the 1 whose actor is not. The other one keeps 120 live units in that layer. Such a critic returns one "
        "number whatever the action.")
    assert text.endswith("the action cost of 0.03 cannot reach it through them.")
    assert dead_critics.dead_sentence(found[1:], (400, 300), 1) == (
        "None of the 1 critic has lost every unit where the action enters (300 units), on a "
        "fresh episode of its actor. It keeps 120 live units in that layer.")
    assert dead_critics.dead_sentence(found[:1], (400, 300), 1).startswith(
        "Of the 1 critic, 1 has no live unit left where the action enters (300 units), on a "
        "fresh episode of its actor. Every actor of theirs is pinned on it. Such a critic")
    # A pinned actor whose critic still depends on the action: what that critic ranks.
    held = dataclasses.replace(found[1], pinned=True)
    assert dead_critics.dead_sentence([found[0], held], (400, 300), 1, 0.03).endswith(
        "The critic of the pinned actor that still depends on the action values its actor's "
        "action above rest by +0.125. The true difference, for an actor at full force that "
        "never reaches the band, is -0.03. It ranks the actor's rail best of the grid on 100% "
        "of the steps.")
    two = [held, dataclasses.replace(held, trial=6, preference=0.075, rail_best=0.5)]
    assert dead_critics.dead_sentence([found[0], *two], (400, 300), 1, 0.03).endswith(
        "by a median of +0.100. The true difference, for an actor at full force that never "
        "reaches the band, is -0.03. They rank the actor's rail best of the grid on a median "
        "of 75% of the steps.")


def test_a_rerun_matches_only_the_full_trials_it_reran_on_the_same_processor():
    from ddpg.experiments.store import ExperimentResult

    experiment = load_registry().resolve("sparse_k4_warmup10k", "full")
    returns = np.arange(3 * 4 * 2, dtype=np.float32).reshape(3, 4, 2)
    amd, intel = {"cpu": "AMD EPYC"}, {"cpu": "Intel(R) Xeon(R) Processor"}
    groups = [{"trials": [0], "device": intel}, {"trials": [2, 5], "device": amd}]
    result = ExperimentResult(experiment, {"eval_steps": np.arange(4) * 10, "test_returns": returns},
                              {"trials": [0, 2, 5], "groups": groups}, None)
    stored = {"trials": np.array([2, 5]), "eval_steps": np.arange(2) * 10,
              "test_returns": returns[1:, :2].copy(), "manifest": {"device": amd}}
    assert dead_critics.rerun_matches(stored, result) == "equal"
    stored["test_returns"][1, 1, 0] += 1e-6
    assert dead_critics.rerun_matches(stored, result) == "differ"
    assert dead_critics.rerun_matches({**stored, "trials": np.array([0, 2])}, result) == "other machine"
    assert dead_critics.rerun_matches({**stored, "trials": np.array([1])}, result) == "not shown"
    # A full result still being produced: the trials it holds are compared, and only those.
    ahead = np.concatenate([returns[1:2, :2], np.zeros((1, 2, 2), np.float32)])
    assert dead_critics.rerun_matches(
        {**stored, "trials": np.array([2, 7]), "test_returns": ahead}, result) == "equal"
    ahead[0, 0, 0] += 1.0
    assert dead_critics.rerun_matches(
        {**stored, "trials": np.array([2, 7]), "test_returns": ahead}, result) == "differ"
    # An analysis that changed the agent is not compared with the trials it starts like.
    changed = analyses.resolve_critic_ranking("x", {**SPEC, "overrides": {"critic_activation": "leaky_relu"}},
                                     "experiments.yaml", load_registry())
    assert dead_critics.rerun_matches({**stored, "analysis": changed}, result) == "changed"
    same = analyses.resolve_critic_ranking("x", SPEC, "experiments.yaml", load_registry())
    assert dead_critics.rerun_matches(
        {**stored, "test_returns": returns[1:, :2], "analysis": same}, result) == "equal"


def test_the_rerun_phrase_names_each_answer():
    assert dead_critics.rerun_phrase({"a": "equal", "b": "not shown"}) == (
        "The reruns of a scored exactly what the full trials scored at every evaluation they "
        "share. They are those trials' first steps. The reruns of b were not compared: the "
        "page does not show the full trials they rerun.")
    assert dead_critics.rerun_phrase({"c": "other machine"}).startswith(
        "The reruns of c ran on another processor model")
    with pytest.raises(ValueError, match="matches: unknown answers \\['maybe'\\]"):
        dead_critics.rerun_phrase({"d": "maybe"})


def test_unchanged_counts_the_trials_whose_test_returns_stop_changing_to_the_bit():
    from ddpg.book import measures
    from ddpg.experiments.store import ExperimentResult

    experiment = load_registry().resolve("sparse_k4_warmup10k", "full")
    total = experiment.run.total_steps
    steps = np.array([0, total // 4, total // 2, 3 * total // 4, total])
    returns = np.array([[[1, 1], [2, 2], [3, 3], [3, 3], [3, 3]],   # the same from 1/2 on
                        [[1, 1], [2, 2], [3, 3], [4, 4], [3, 3]],   # changed at the end
                        [[5, 5]] * 5,                                # never changed
                        [[1, 2], [3, 3], [3, 3], [3, 4], [3, 3]]],  # one episode changed
                       np.float32)
    result = ExperimentResult(experiment, {"eval_steps": steps, "test_returns": returns}, {}, None)
    np.testing.assert_array_equal(measures.unchanged_since(result),
                                  [total // 2, total, 0, total])
    assert measures.unchanged_over_later_half(result).tolist() == [True, False, True, False]
    assert dead_critics.unchanged_rows({"k4": result}) == [
        {"run": "k4", "trials unchanged over the later half": "2/4",
         "unchanged from step (median)": f"{total // 4:,}"}]


def test_the_action_cost_is_the_sparse_rewards_own():
    registry = load_registry()
    assert dead_critics.sparse_action_cost(registry.resolve("sparse_k4_warmup10k", "full").task) == 0.03
    with pytest.raises(ValueError, match="task.reward: .*got 'swingup'; allowed: 'sparse'"):
        dead_critics.sparse_action_cost(registry.resolve("baseline", "full").task)


def _tiny(batch_size=16):
    """An edit of the declared registry: a tiny full profile and reference, and one
    critic_ranking analysis of it (the whole analysis in about a minute of CPU)."""
    def edit(spec):
        for profile in ("full", "pilot"):
            spec["profiles"][profile].update(seeds=2, eval_every=1000, eval_episodes=1)
        spec["experiments"]["baseline"].update(budget=3000, overrides={
            "actor_hidden": [16, 16], "critic_hidden": [16, 16], "warmup_steps": 500,
            "batch_size": batch_size})
        spec["analyses"] = {"tiny_ranking": {"kind": "critic_ranking", "experiment": "baseline",
                                             "steps": 2000, "trials": [0, 1], "actions": 5}}
    return edit


def test_the_analysis_reruns_the_full_trials_first_steps_and_is_stored(declared_registry):
    registry = declared_registry(_tiny())
    spec = registry.resolve_analysis("tiny_ranking")
    with pytest.raises(ExperimentNotRun, match="run it first: python -m ddpg analyse tiny_ranking"):
        load_analysis("tiny_ranking", registry)
    analysis_run.run(spec, show_progress=False)
    stored = load_analysis("tiny_ranking", registry)
    assert stored["manifest"]["config_hash"] == spec.config_hash
    np.testing.assert_array_equal(stored["eval_steps"], [0, 1000, 2000])
    np.testing.assert_array_equal(stored["grid"], [-1, -0.5, 0, 0.5, 1])
    episode = spec.experiment.task.episode_length
    assert stored["q_grid"].shape == (2, episode, 5)
    assert stored["action"].shape == stored["q_actor"].shape == (2, episode)
    assert stored["alive"].shape == (2, 2) and (stored["alive"] <= 16).all()
    assert [r.trial for r in dead_critics.rankings(stored)] == [0, 1]
    # The reruns are the full trials' first steps, to the bit, on this machine.
    full = runner.run_experiment(registry.resolve("baseline", "full"), show_progress=False)
    np.testing.assert_array_equal(full.eval_steps[:3], stored["eval_steps"])
    np.testing.assert_array_equal(full.test_returns[:, :3], stored["test_returns"])
    assert dead_critics.rerun_matches(stored, full) == "equal"
    # The analysis knows its experiment's config: another batch size is another analysis.
    other = declared_registry(_tiny(batch_size=32))
    assert other.resolve_analysis("tiny_ranking").config_hash != spec.config_hash
    with pytest.raises(ExperimentNotRun):
        load_analysis("tiny_ranking", other)


def test_the_remedy_sentence_sets_the_changed_critics_beside_the_same_trials_without_it():
    registry = load_registry()
    spec = {**SPEC, "trials": [3, 5]}
    steps = np.array([0, 10000, 20000])
    before = {**_stored(), "analysis": analyses.resolve_critic_ranking("x", spec, "e", registry),
              "eval_steps": steps,
              # Trial 3 the same from the start, trial 5 changing at the last evaluation.
              "test_returns": np.array([[[-30.0, -30.0]] * 3, [[-9.0, -9.0]] * 2 + [[-8.0, -7.0]]])}
    leaky = analyses.resolve_critic_ranking("y", {**spec, "overrides": {"critic_activation": "leaky_relu"}},
                                   "e", registry)
    rising = np.tile(np.array([-3.0, -2.5, -2.0, -1.5, -1.0]), (4, 1))  # best at a = 1
    after = {**before, "analysis": leaky, "q_grid": np.stack([rising, rising]),
             "alive": np.array([[395, 4], [400, 120]]),
             "test_returns": np.array([[[-30.0, -29.0]] * 2 + [[-28.0, -28.0]],
                                       [[-9.0, -9.0]] * 3])}
    text = dead_critics.remedy_sentence(before, after, "a leaky critic")
    assert text == (
        "With a leaky critic, the same 2 trials at the same step (without it in brackets): 1 of "
        "them end pinned on the fresh episode (1); a median of 62 of the 300 units where the "
        "action enters have a positive output at some state and action (60); the critics are "
        "flat in the action on a median of 0% of the steps (50%); the last evaluation's median "
        "test return is -18.5 (-18.8); and 1 of the 2 trials' test episodes were the same to "
        "the bit over the later half of the run (1). Of the 1 still pinned, 1 has a critic "
        "that ranks the actor's rail best of the grid on most steps of the episode; their "
        "actions are exactly at the rail, where tanh passes no gradient at all, on a median of "
        "100% of the steps. A critic that cannot go flat does not free them, then: the actor's "
        "own tanh, saturated, holds it at the rail whatever its critic's slope.")
    # Critics that prefer rest are named; an actor off its rail by a hair is not frozen.
    after["q_actor"] = np.array([[-2.5] * 4, [-1.75, -1.85, -1.9, -1.95]])
    after["action"] = np.array([[0.999] * 4, [0.5, 0.3, 0.2, 0.1]])
    assert dead_critics.remedy_sentence(before, after, "x").endswith(
        "1 has a critic that ranks the actor's rail best of the grid on most steps of the "
        "episode, and 1 has a critic that values rest above the actor's action (a median of "
        "-0.5000), a slope that points off the rail; their actions are exactly at the rail, "
        "where tanh passes no gradient at all, on a median of 0% of the steps.")
    after["action"] = np.array([[0.0] * 4, [0.5, 0.3, 0.2, 0.1]])
    # Freed actors are weighed against an actor at rest, which scores 0 on the sparse reward.
    assert dead_critics.remedy_sentence(before, after, "x").endswith(
        " No actor ends pinned. Yet none of the 2 scores above the 0 of an actor at rest at any "
        "evaluation: off the rail, they have not found the goal in these 20,000 steps.")
    after["test_returns"] = np.array([[[-30.0, -29.0], [1.0, 2.0], [-28.0, -28.0]],
                                      [[-9.0, -9.0]] * 3])
    assert dead_critics.remedy_sentence(before, after, "x").endswith(
        " No actor ends pinned. Yet none of the 2 scores above the 0 of an actor at rest at the "
        "last evaluation; 1 did at an earlier one and fell back.")
    after["test_returns"] = np.array([[[-30.0, -29.0]] * 2 + [[1.0, 2.0]], [[-9.0, -9.0]] * 3])
    assert dead_critics.remedy_sentence(before, after, "x").endswith(
        " No actor ends pinned. 1 of the 2 scores above the 0 of an actor at rest, earning more "
        "at the goal than its actions cost.")
    with pytest.raises(ValueError, match="after: the same trials and steps as before"):
        dead_critics.remedy_sentence(before, {**after, "analysis": _resolve()}, "x")


def test_the_remedies_table_has_one_row_per_analysis_of_the_same_trials():
    registry = load_registry()
    spec = {**SPEC, "trials": [3, 5]}
    before = {**_stored(), "analysis": analyses.resolve_critic_ranking("x", spec, "e", registry),
              "test_returns": np.array([[[-30.0, -30.0]] * 3, [[-9.0, -7.0]] * 3])}
    walled = analyses.resolve_critic_ranking(
        "y", {**spec, "overrides": {"critic_activation": "leaky_relu",
                                    "actor_saturation_penalty": 1.0}}, "e", registry)
    after = {**before, "analysis": walled, "action": np.array([[0.0] * 4, [0.5] * 4]),
             "test_returns": np.array([[[-3.0, -1.0]] * 3, [[1.0, 3.0]] * 3])}
    rows = dead_critics.remedy_rows({"none": before, "both": after})
    assert [(r["analysis"], r["critic"], r["actor's saturation cost"]) for r in rows] == [
        ("none", "relu", "0"), ("both", "leaky_relu", "1")]
    assert [r["last test return (median)"] for r in rows] == ["-19.0", "0.0"]
    assert [r["trials above 0"] for r in rows] == ["0 of 2", "1 of 2"]
    assert [r["trials above 0 at some evaluation"] for r in rows] == ["0 of 2", "1 of 2"]
    assert rows[1]["steps with a exactly at a rail (median)"] == "0%"
    with pytest.raises(ValueError, match="analyses: the same trials and steps in every one"):
        dead_critics.remedy_rows({"none": before, "other": {**after, "analysis": _resolve()}})


def test_the_two_by_two_sentence_names_each_change_by_what_it_did_with_either_other():
    registry = load_registry()
    spec = {**SPEC, "trials": [3, 5]}
    steps = np.array([0, 10000, 20000])
    frozen = np.array([[[-30.0, -30.0]] * 3, [[-9.0, -9.0]] * 3])
    moving = np.array([[[-30.0, -29.0], [-28.0, -27.0], [-26.0, -25.0]],
                       [[-9.0, -8.0], [3.0, 4.0], [-5.0, -4.0]]])

    def cell(overrides, pinned, flat, returns):
        analysis = analyses.resolve_critic_ranking("c", {**spec, "overrides": overrides} if overrides
                                          else spec, "e", registry)
        stored = _stored()
        rising = np.tile(np.array([-3.0, -2.5, -2.0, -1.5, -1.0]), (4, 1))
        stored["q_grid"] = np.stack([np.full((4, 5), -2.0) if flat else rising, rising])
        stored["action"] = np.array([[1.0 if pinned else 0.1] * 4, [0.5, 0.3, 0.2, 0.1]])
        return {**stored, "analysis": analysis, "eval_steps": steps, "test_returns": returns}

    leaky, wall = {"critic_activation": "leaky_relu"}, {"actor_saturation_penalty": 1.0}
    none = cell({}, True, True, frozen)
    text = dead_critics.two_by_two_sentence(
        none, cell(leaky, True, False, frozen), cell(wall, False, True, frozen),
        cell({**leaky, **wall}, False, False, moving))
    assert text == (
        "The four reruns start from the same 2 trials and run 20,000 steps. Their counts show "
        "it: the saturation cost leaves fewer actors pinned, with either critic. And the leaky "
        "critic goes flat "
        "less often, with either actor. Only with both changes does every trial keep "
        "changing. None of them scores above 0 at the last evaluation, with a remedy or without. "
        "Of the 8 runs, 1 did at an earlier one and fell back. Whether a remedied actor holds the goal "
        "over a full run is an experiment of its own.")
    # A change that helps with one value of the other only is not credited.
    same = dead_critics.two_by_two_sentence(none, cell(leaky, True, False, frozen),
                                            cell(wall, True, True, frozen),
                                            cell({**leaky, **wall}, False, False, frozen))
    assert "Their counts show it: the leaky critic goes flat less often, with either actor." in same
    assert "saturation cost leaves" not in same and "Only with both" not in same
