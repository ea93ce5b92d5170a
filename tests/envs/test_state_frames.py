"""State frames (a diagnostic): the state vector survives the frame, the augmentation and the encoder."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from minco_cli.envs import EnvSettings, make_env
from minco_cli.envs.state_frames import capacity, decode_state, encode_state
from minco_cli.trainer.augment import random_shift
from minco_cli.trainer.config import ConfigError
from minco_cli.trainer.networks import StateCodeEncoder
from minco_cli.trainer.presets import resolve_config


def _as_model_input(frames: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(frames).float() / 127.5 - 1.0  # the world model's scaling


def test_values_come_back_to_quantisation_precision() -> None:
    values = np.array([0.0, 1e-3, -0.37, 0.999, -2.5, 12.0, -300.0, 2500.0])
    decoded = decode_state(_as_model_input(encode_state(values, 64))).numpy()
    assert decoded.shape == (capacity(),)
    # 16 bits over symlog's [-8, 8]: 2.4e-4 in symlog units, relative error 2.4e-4 for large values
    np.testing.assert_allclose(decoded[: len(values)], values, rtol=3e-4, atol=3e-4)
    np.testing.assert_allclose(decoded[len(values) :], 0.0, atol=3e-4)


def test_values_survive_the_random_shift_augmentation() -> None:
    rng = np.random.default_rng(0)
    states = rng.normal(0, 3, (6, 5))
    frames = np.stack([encode_state(state, 64) for state in states])[:, None]  # (T=6, B=1, 3, 64, 64)
    shifted = random_shift(_as_model_input(frames).repeat(1, 4, 1, 1, 1), max_shift=0.05, shift_per="sequence")
    decoded = decode_state(shifted)[..., :5]
    for sequence in range(4):
        np.testing.assert_allclose(decoded[:, sequence].numpy(), states, rtol=3e-4, atol=3e-4)


def test_too_many_values_or_too_small_an_image_is_refused() -> None:
    with pytest.raises(ValueError, match="at most 64 values"):
        encode_state(np.zeros(65), 64)
    with pytest.raises(ValueError, match="image_size >= 40"):
        encode_state(np.zeros(3), 32)


def test_dmc_state_frames_carry_the_task_state_observation() -> None:
    env = make_env(EnvSettings(task="dmc:cartpole-balance", time_limit=20, options={"state_frames": True}), seed=0)
    frame, _ = env.reset(seed=3)
    for _ in range(3):
        frame, *_ = env.step(np.array([0.7], np.float32))
    state = np.concatenate(list(env.env.state_observation().values()))
    assert state.shape == (5,) and np.abs(state[3:]).max() > 0.01  # it moved
    np.testing.assert_allclose(decode_state(_as_model_input(frame))[:5].numpy(), state, rtol=3e-4, atol=3e-4)
    env.close()


def test_state_code_encoder_maps_frames_to_embeddings() -> None:
    encoder = StateCodeEncoder(embedding_size=32, hidden_size=16)
    frames = np.stack([encode_state(np.full(5, value), 64) for value in (0.0, 1.0)])
    embeddings = encoder(_as_model_input(frames)[None])
    assert embeddings.shape == (1, 2, 32)
    assert not torch.allclose(embeddings[0, 0], embeddings[0, 1])  # different states, different embeddings


@pytest.mark.parametrize(
    "overrides",
    [{"network.encoder": "state_code"}, {"env.options": {"state_frames": True}}],
)
def test_encoder_and_frames_must_go_together(overrides: dict) -> None:
    with pytest.raises(ConfigError, match="network.encoder=state_code and the dmc env option state_frames=true go together"):
        resolve_config("minco", "dmc:cartpole-balance", 0, overrides)
