"""Presets reproduce the paper's settings; bad settings are refused with the setting named."""

import pytest

from minco_cli.trainer.config import ConfigError, config_from_dict
from minco_cli.trainer.presets import PRESETS, resolve_config, table_ii_row


def test_minco_preset_is_the_papers_setting():
    config = resolve_config("minco", "dmc_distracted:walker-walk", 3)
    assert (config.kl.a, config.kl.b, config.kl.c) == (8e-5, 5.0, 0.15)  # Table II
    assert config.kl.schedule == "tvd" and config.kl.balance_ratio == 5.0  # alpha = 5/6
    assert config.loss.representation == "simsiam" and config.loss.inverse_dynamics == "cross"
    assert config.augmentation.views == 2 and config.augmentation.shift_per == "sequence"
    network = config.network
    assert (network.embedding_size, network.belief_size, network.state_size, network.hidden_size) == (1024, 200, 30, 200)
    schedule = config.schedule
    assert (schedule.batch_size, schedule.sequence_length, schedule.train_steps) == (50, 50, 100)
    assert (schedule.train_every_env_steps, schedule.total_env_steps, config.env.action_repeat) == (1000, 1_000_000, 2)
    assert (config.optim.model_lr, config.optim.actor_lr, config.optim.value_lr, config.optim.grad_clip) == (3e-4, 8e-5, 8e-5, 100.0)
    assert (config.behavior.horizon, config.behavior.gamma, config.behavior.lambda_) == (15, 0.99, 0.95)
    assert config.seed == 3


def test_table_ii_rows_reach_their_tasks():
    assert resolve_config("minco", "dmc:walker-run").kl.a == 8e-6
    assert resolve_config("minco", "dmc_distracted:cartpole-swingup").kl.c == 0.0025
    assert table_ii_row("maniskill:LiftCube") == (8e-6, 4.0, 0.0025)
    assert table_ii_row("toy:reach") is None


def test_dreamer_and_repo_presets():
    dreamer = resolve_config("dreamer", "dmc:cheetah-run")
    assert dreamer.kl.schedule == "constant" and dreamer.kl.weight == 1.0 and dreamer.kl.free_nats == 3.0
    assert dreamer.kl.balance_ratio is None and dreamer.loss.representation == "reconstruction"
    repo = resolve_config("repo", "dmc:cheetah-run")
    assert repo.kl.schedule == "dual" and repo.kl.target_kl == 3.0 and repo.loss.representation == "none"


def test_no_tvd_variant_uses_the_tasks_c_as_constant_beta():
    config = resolve_config("minco-no-tvd", "dmc_distracted:hopper-stand")
    assert config.kl.schedule == "constant" and config.kl.weight == 0.015


def test_every_preset_resolves():
    for method in PRESETS:
        resolve_config(method, "toy:reach")


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"kl.aa": 1}, "kl.aa.*did you mean a"),
        ({"kl.a": "fast"}, "kl.a"),
        ({"augmentation.views": 1}, "inverse_dynamics=cross needs augmentation.views=2|simsiam needs augmentation.views=2"),
        ({"loss.representation": "pixels"}, "loss.representation"),
        ({"loss.scales": {"reward": 1.0, "kl": 1.0}}, "no scale for active loss"),
        ({"schedule.sequence_length": 900, "env.time_limit": 100}, "longer than an episode"),
        ({"schedule.sequence_length": 60, "env.train_time_limit": 100}, r"longer than an episode \(51 frames = env.train_time_limit"),
        ({"env.train_time_limit": 1}, "env.train_time_limit=1 must be >= env.action_repeat=2"),
        ({"replay.capacity": 10}, "replay.capacity"),
        ({"env.image_size": 128}, "env.image_size=128: the networks take 64 x 64 frames"),
        ({"env.image_size": 7}, "env.image_size=7"),
    ],
)
def test_bad_settings_name_the_setting(overrides, message):
    with pytest.raises(ConfigError, match=message):
        resolve_config("minco", "toy:reach", 0, overrides)


def test_unknown_method_suggests_close_names():
    with pytest.raises(ConfigError, match="Did you mean minco"):
        resolve_config("minko", "toy:reach")


def test_round_trip_through_dict():
    config = resolve_config("repo-simsiam", "toy:reach", 4, {"kl.target_kl": 2.5})
    assert config_from_dict(config.to_dict()) == config
