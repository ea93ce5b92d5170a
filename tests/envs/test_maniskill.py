"""Realistic ManiSkill on the CPU (SAPIEN with lavapipe): composited backgrounds, .glb arenas, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from minco_cli.envs import EnvSettings, make_env
from minco_cli.envs.maniskill import ManiSkillSetupError, ensure_xdg_runtime_dir
from minco_cli.envs.options import EnvOptionError

ensure_xdg_runtime_dir()
pytest.importorskip("mani_skill", reason="mani-skill is not installed (pip install mani-skill sapien)")

# SAPIEN on the CPU: a few seconds per environment; run by `make test-slow` (and CI)
pytestmark = pytest.mark.slow

REPO_EPISODE_STEPS = 100


def _settings(task: str, videos: str | None = None, **options: object) -> EnvSettings:
    return EnvSettings(task=f"maniskill:{task}", action_repeat=1, time_limit=REPO_EPISODE_STEPS, videos=videos, options=dict(options))


def test_push_cube_steps_with_composited_background(video_dirs: dict[str, Path]) -> None:
    env = make_env(_settings("PushCube", str(video_dirs["train"])), seed=0)
    observation, _ = env.reset(seed=0)
    assert observation.shape == (3, 64, 64) and observation.dtype == np.uint8 and env.action_dim == 7
    inner = env.env
    undistracted = inner.render_undistracted()
    mask = inner.background_mask(inner.env.sensor_frames())
    assert 0.5 < mask.mean() < 0.99  # robot and cube stay, the empty world is replaced
    assert np.array_equal(observation[:, ~mask], undistracted[:, ~mask])
    previous = observation
    for _ in range(3):
        observation, reward, terminated, truncated, info = env.step(np.random.default_rng(0).uniform(-1, 1, 7))
        assert 0.0 < reward < 11.0 and not terminated and not truncated and info["success"] is False
        assert (observation[:, mask] != previous[:, mask]).any()
        previous = observation
    env.close()


def _write_box_glb(path: Path) -> None:
    import trimesh

    box = trimesh.creation.box(extents=(6.0, 6.0, 0.2))
    box.export(path)


def test_repo_protocol_loads_a_glb_arena(tmp_path: Path) -> None:
    scene = tmp_path / "room.glb"
    _write_box_glb(scene)
    env = make_env(_settings("LiftCube", protocol="repo", scene=str(scene)), seed=0)
    observation, _ = env.reset(seed=0)
    # Without an arena about 87% of the view is empty (black); the slab 0.8 m below fills most of it.
    empty = (observation < 10).all(axis=0)
    assert empty.mean() < 0.6
    assert (observation[:, 48:] > 100).all(axis=0).mean() > 0.5  # lower rows show the lit slab
    env.close()


def test_repo_protocol_needs_a_scene(tmp_path: Path) -> None:
    with pytest.raises(EnvOptionError, match="scene"):
        make_env(_settings("PushCube", protocol="repo"), seed=0)
    with pytest.raises(ManiSkillSetupError, match="names no .glb"):
        make_env(_settings("PushCube", protocol="repo", scene=str(tmp_path / "*.glb")), seed=0)


def test_turn_faucet_without_assets_says_how_to_get_them(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mani_skill

    monkeypatch.setattr(mani_skill, "ASSET_DIR", tmp_path)
    with pytest.raises(ManiSkillSetupError, match="download_asset partnet_mobility_faucet"):
        make_env(_settings("TurnFaucet"), seed=0)
