"""Distracted DMC and its video sources: masks, moving backgrounds, train/eval sets, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from minco_cli.envs import EnvSettings, make_env
from minco_cli.envs.distracted import repo_background_mask
from minco_cli.envs.videos import VideoSourceError, decode_video, resolve_video_files

SHORT = 20


def _env(task: str, videos: str | None, mode: str = "train", eval_videos: str | None = None, seed: int = 0, **options: object):
    settings = EnvSettings(
        task=f"dmc_distracted:{task}", time_limit=SHORT, videos=videos, eval_videos=eval_videos, options=dict(options)
    )
    return make_env(settings, seed=seed, mode=mode)  # type: ignore[arg-type]


def test_repo_mask_is_strict_blue_dominance() -> None:
    pixels = np.array([[[10, 20, 30], [30, 20, 30], [10, 30, 30], [0, 0, 1], [5, 5, 5], [200, 100, 50]]], dtype=np.uint8)
    assert repo_background_mask(pixels).tolist() == [[True, False, False, True, False, False]]


@pytest.mark.parametrize("protocol", ["repo", "segmentation"])
def test_background_changes_every_step(video_dirs: dict[str, Path], protocol: str) -> None:
    env = _env("walker-walk", str(video_dirs["train"]), protocol=protocol)
    previous = env.reset(seed=0)[0]
    for _ in range(3):
        observation = env.step(np.zeros(env.action_dim))[0]
        background = env.env.background_mask(env.env.env.render_rgb())
        assert (observation[:, background] != previous[:, background]).any()
        previous = observation


def test_repo_protocol_writes_gray_frames_where_blue_dominates(video_dirs: dict[str, Path]) -> None:
    env = _env("cartpole-swingup", str(video_dirs["train"]), protocol="repo").env
    env.reset(seed=0)
    clean = env.env.render_rgb()
    mask = repo_background_mask(clean)
    distracted = env.render().transpose(1, 2, 0)
    assert mask.mean() > 0.5  # skybox and the blue floor
    assert np.array_equal(distracted[~mask], clean[~mask])
    gray = distracted[mask]
    assert np.array_equal(gray[:, 0], gray[:, 1]) and np.array_equal(gray[:, 1], gray[:, 2])
    assert len(env.background) == 1000


def test_segmentation_keeps_every_agent_pixel(video_dirs: dict[str, Path]) -> None:
    env = _env("walker-run", str(video_dirs["train"]), protocol="segmentation").env
    env.reset(seed=1)
    env.step(np.ones(env.action_dim))
    undistracted = env.render_undistracted()
    segmentation = env.env.renderer.render_segmentation()
    agent = ~env.background_mask(undistracted.transpose(1, 2, 0))
    distracted = env.render()
    assert 0.01 < agent.mean() < 0.5
    assert np.array_equal(distracted[:, agent], undistracted[:, agent])
    assert (segmentation[agent, 0] >= 0).all()  # every kept pixel shows a body or non-floor geom
    assert np.array_equal(distracted[:, ~agent].T, np.broadcast_to(env._frame, (64, 64, 3))[~agent])


def test_video_does_not_rewind_at_reset_and_resumes_from_state(video_dirs: dict[str, Path]) -> None:
    env = _env("cartpole-swingup", str(video_dirs["train"]))
    env.reset(seed=0)
    start = env.state_dict()["video_position"]
    env.step(np.zeros(env.action_dim))  # action repeat 2: two frames
    env.reset(seed=5)  # one more frame; the start is not redrawn
    assert env.state_dict()["video_position"] == (start + 3) % 1000
    twin = _env("cartpole-swingup", str(video_dirs["train"]))
    twin.load_state_dict(env.state_dict())
    action = np.full(env.action_dim, 0.3)
    twin.reset(seed=9)
    env.reset(seed=9)
    assert np.array_equal(env.step(action)[0], twin.step(action)[0])


def test_train_and_eval_video_sets_stay_apart(video_dirs: dict[str, Path]) -> None:
    train_frames = np.concatenate([decode_video(path, 64, True) for path in resolve_video_files(str(video_dirs["train"]))])
    eval_env = _env("walker-walk", str(video_dirs["train"]), mode="eval", eval_videos=str(video_dirs["eval"]))
    eval_bank = eval_env.env.background.frames
    eval_files = resolve_video_files(str(video_dirs["eval"]))
    eval_frames = np.concatenate([decode_video(path, 64, True) for path in eval_files])
    sample = eval_bank[::97]
    assert all((eval_frames == frame).all(axis=(1, 2, 3)).any() for frame in sample)
    assert not any((train_frames == frame).all(axis=(1, 2, 3)).any() for frame in sample)


def test_eval_without_eval_videos_copies_the_training_source(video_dirs: dict[str, Path]) -> None:
    train = _env("walker-walk", str(video_dirs["train"]), seed=3)
    evaluation = _env("walker-walk", str(video_dirs["train"]), mode="eval", seed=3)
    assert np.array_equal(train.env.background.frames, evaluation.env.background.frames)
    assert train.state_dict() == evaluation.state_dict()


def test_procedural_default_moves_without_videos() -> None:
    env = _env("walker-walk", None, protocol="segmentation")
    first = env.reset(seed=0)[0]
    second = env.step(np.zeros(env.action_dim))[0]
    assert (first != second).mean() > 0.3


def test_glob_matching_nothing_is_named(tmp_path: Path) -> None:
    pattern = str(tmp_path / "nothing" / "*.mp4")
    with pytest.raises(VideoSourceError, match="matches no files"):
        _env("walker-walk", pattern)


def test_undecodable_file_is_named(tmp_path: Path) -> None:
    broken = tmp_path / "broken.mp4"
    broken.write_bytes(b"not a video at all")
    with pytest.raises(VideoSourceError, match="broken.mp4"):
        _env("walker-walk", str(tmp_path / "*.mp4"))


def test_videos_of_any_size_and_rate_are_resized(video_dirs: dict[str, Path]) -> None:
    clip = decode_video(resolve_video_files(str(video_dirs["eval"]))[0], 48, False)
    assert clip.shape[1:] == (48, 48, 3) and clip.dtype == np.uint8 and not clip.flags.writeable
