"""Configs: Table 4.1 defaults, overrides, and bad input that names the field."""
import pytest

from ddpg.agents.config import DDPGConfig, DQNConfig, config_class, to_dict, with_overrides
from ddpg.training.run_config import RunConfig


def test_ddpg_defaults_are_table_4_1():
    c = DDPGConfig()
    assert (c.batch_size, c.actor_learning_rate, c.critic_learning_rate) == (32, 1e-4, 1e-3)
    assert (c.actor_weight_decay, c.critic_weight_decay, c.target_update_rate) == (0.0, 1e-2, 1e-3)
    assert (c.replay_capacity, c.noise_sigma, c.noise_theta, c.discount) == (500_000, 0.2, 0.15, 0.99)
    assert c.warmup_steps == 50_000 and c.batch_norm == "off" and c.use_replay


def test_ddpg_defaults_follow_the_authors_code_where_the_thesis_is_silent():
    c = DDPGConfig()
    assert c.noise_dt == 1.0                                    # ddpg.py line 54
    assert (c.actor_final_init, c.critic_final_init) == (3e-3, 3e-4)  # ddpg_nets_dm.py
    assert c.critic_action_layer == 1 and c.time_limit == "terminal"  # run.py line 81
    assert DQNConfig().time_limit == "terminal"
    with pytest.raises(ValueError, match="time_limit: unknown 'cut'; allowed: terminal, bootstrap"):
        DDPGConfig(time_limit="cut")


def test_overrides_parse_command_line_strings():
    c = with_overrides(DDPGConfig(), {"batch_size": "256", "use_replay": "false",
                                      "actor_hidden": "64,64", "target_update_rate": "0.005",
                                      "warmup_steps": "10_000"})
    assert c.batch_size == 256 and c.use_replay is False and c.actor_hidden == (64, 64)
    assert c.target_update_rate == 0.005 and c.warmup_steps == 10_000
    assert with_overrides(DDPGConfig(), {"actor_learning_rate": 1}).actor_learning_rate == 1.0
    assert to_dict(c)["actor_hidden"] == [64, 64]


@pytest.mark.parametrize("overrides,message", [
    ({"batchsize": 3}, r"DDPGConfig: unknown field 'batchsize' \(did you mean 'batch_size'\?\); "
                       r"allowed: batch_size, "),
    ({"batch_size": "many"}, "batch_size: cannot read 'many' as an integer"),
    ({"batch_size": 2.5}, "batch_size: must be an integer, got 2.5"),
    ({"batch_size": 0}, "batch_size: must be > 0"),
    ({"use_replay": "maybe"}, r"use_replay: cannot read 'maybe' as a boolean"),
    ({"batch_norm": "layer"}, "batch_norm: unknown 'layer'; allowed: off, canonical, ddpg_paper"),
    ({"target_update_rate": 0.0}, r"target_update_rate: must be in \(0, 1\]"),
    ({"discount": 1.5}, r"discount: must be in \[0, 1\]"),
    ({"warmup_steps": -1}, "warmup_steps: must be >= 0"),
    ({"batch_size": 64, "replay_capacity": 32},
     "batch_size: 64 is larger than replay_capacity 32"),
    ({"critic_hidden": "400"}, "critic_action_layer: must be a hidden layer of critic_hidden"),
    ({"noise": "gaussian"}, "noise: unknown 'gaussian'; allowed: ou, none"),
])
def test_bad_ddpg_overrides_name_the_field(overrides, message):
    with pytest.raises(ValueError, match=message):
        with_overrides(DDPGConfig(), overrides)


def test_bad_dqn_config():
    with pytest.raises(ValueError, match="num_actions: must be >= 2"):
        DQNConfig(num_actions=1)
    with pytest.raises(ValueError, match="DQNConfig: unknown field 'actor_learning_rate'"):
        with_overrides(DQNConfig(), {"actor_learning_rate": 1e-3})
    with pytest.raises(ValueError, match="algorithm: unknown 'ppo'; allowed: ddpg, dqn"):
        config_class("ppo")


def test_without_replay_a_batch_larger_than_the_capacity_is_fine():
    c = DDPGConfig(use_replay=False, replay_capacity=10)
    assert c.memory_capacity == 32


@pytest.mark.parametrize("run,message", [
    (RunConfig(total_steps=-5), "total_steps: must be an integer >= 1, got -5"),
    (RunConfig(total_steps=1000, eval_every=150), "eval_every: must be a multiple of episode_length"),
    (RunConfig(total_steps=1500, eval_every=1000), "total_steps: must be a multiple of eval_every"),
    (RunConfig(total_steps=1000, eval_every=1000, backend="gpu"), "backend: unknown 'gpu'"),
    (RunConfig(total_steps=1000, eval_every=1000, seeds=(1, 1)), "seeds: must be distinct"),
    (RunConfig(total_steps=1000, eval_every=1000, seeds=()), "seeds: must be one or more"),
])
def test_bad_run_config(run, message):
    with pytest.raises(ValueError, match=message):
        run.validate(episode_length=100)


def test_a_field_added_later_is_hashed_only_away_from_what_older_code_did():
    from ddpg.agents import config as config_lib
    from ddpg.agents.config import DDPGConfig

    for field, old in config_lib.ADDED_FIELDS.items():
        assert getattr(DDPGConfig(), field) == old
        assert field not in config_lib.to_dict(DDPGConfig())
        assert field in config_lib.all_fields(DDPGConfig())
    leaky = DDPGConfig(critic_activation="leaky_relu")
    assert config_lib.to_dict(leaky)["critic_activation"] == "leaky_relu"
    walled = DDPGConfig(actor_saturation_penalty=1.0)
    assert config_lib.to_dict(walled)["actor_saturation_penalty"] == 1.0
    # What is stored builds the same config again.
    stored = {k: tuple(v) if isinstance(v, list) else v
              for k, v in config_lib.to_dict(DDPGConfig()).items()}
    assert DDPGConfig(**stored) == DDPGConfig()
