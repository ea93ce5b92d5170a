"""``env.train_time_limit``: training episodes of their own length, evaluation episodes of ``env.time_limit``."""

import numpy as np

from minco_cli.envs import make_env
from minco_cli.envs.base import EnvSettings
from minco_cli.trainer.config import config_from_dict, total_frames
from minco_cli.trainer.presets import resolve_config


def episode_length(settings: EnvSettings, mode: str) -> int:
    env = make_env(settings, seed=0, mode=mode)
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(env.action_dim, np.float32))
        steps, done = steps + 1, terminated or truncated
    env.close()
    return steps


def test_training_episodes_end_at_the_train_limit_and_evaluation_at_the_time_limit():
    settings = EnvSettings(task="toy:reach", action_repeat=2, time_limit=40, train_time_limit=10)
    assert episode_length(settings, "train") == 5
    assert episode_length(settings, "eval") == 20
    assert episode_length(EnvSettings(task="toy:reach", action_repeat=2, time_limit=40), "train") == 20


def test_the_replay_bound_counts_the_shorter_episodes_final_frames():
    overrides = {
        "env.time_limit": 100, "schedule.total_env_steps": 1000, "schedule.prefill_env_steps": 100,
        "schedule.eval_every_env_steps": 500, "schedule.sequence_length": 8,
    }
    same = resolve_config("dreamer", "toy:reach", 0, overrides)
    short = resolve_config("dreamer", "toy:reach", 0, {**overrides, "env.train_time_limit": 20})
    # 550 agent steps, one final frame per stored episode: 10 agent steps per episode instead of 50
    assert total_frames(short) - total_frames(same) == (550 // 10 - 550 // 50) - (50 - 10)


def test_the_setting_stays_out_of_config_json_while_unset():
    config = resolve_config("minco", "toy:reach")
    assert "train_time_limit" not in config.to_dict()["env"]
    assert config_from_dict(config.to_dict()).env.train_time_limit is None
    shorter = resolve_config("minco", "toy:reach", 0, {"env.train_time_limit": 150})
    assert config_from_dict(shorter.to_dict()).env.train_time_limit == 150
