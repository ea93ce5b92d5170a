"""maniskill:TurnFaucet: its reward and goal as pure functions, and the task stepped with a toy faucet.

PartNet-Mobility's model 5021 cannot be downloaded here, so the end-to-end test writes a faucet-like
URDF (a fixed base ``link_1`` and a lever ``link_0`` on one revolute joint, the link names model
5021's metadata gives) where ManiSkill looks for the model, and runs the real task on it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from minco_cli.envs import EnvSettings, make_env
from minco_cli.envs.maniskill import ManiSkillSetupError, ensure_xdg_runtime_dir

ensure_xdg_runtime_dir()
pytest.importorskip("mani_skill", reason="mani-skill is not installed (pip install mani-skill sapien)")

from minco_cli.envs.maniskill_tasks import (  # noqa: E402  (needs XDG_RUNTIME_DIR first)
    finger_to_switch_distance,
    switch_angles,
    transform_points,
    turn_faucet_reward,
)


def _reference_reward(distance: float, diff: float, last: float, success: bool) -> float:
    """ManiSkill2's TurnFaucet dense reward, written out term by term."""
    if success:
        return 10.0
    reward = 1 - np.tanh(distance * 5.0)
    reward += 3 * (1 - np.tanh(max(diff, 0) * 2.0))
    delta = diff - last
    reward += 5 * (-np.tanh(delta * 2) if diff > 0 else np.tanh(delta * 2))
    return float(reward)


# ------------------------------------------------------------------------------------------------ #
# Pure functions (synthetic inputs).
# ------------------------------------------------------------------------------------------------ #
def test_switch_angles_start_at_the_lower_limit_and_aim_at_ninety_percent() -> None:
    assert switch_angles(0.0, 1.0) == pytest.approx((0.0, 0.9))
    assert switch_angles(-1.0, 1.0) == pytest.approx((-1.0, 0.8))
    assert switch_angles(-np.inf, 2.0)[0] == 0.0
    assert switch_angles(0.5, np.inf) == pytest.approx((0.5, np.pi / 2))
    assert switch_angles(-np.inf, np.inf) == pytest.approx((0.0, np.pi / 2))


def test_transform_points_rotates_then_translates() -> None:
    matrix = np.eye(4)
    matrix[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90 degrees about z
    matrix[:3, 3] = [1.0, 2.0, 3.0]
    points = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
    np.testing.assert_allclose(transform_points(matrix, points), [[1.0, 3.0, 3.0], [0.0, 2.0, 4.0]])


def test_finger_distance_is_the_closest_pair_over_both_fingers() -> None:
    rng = np.random.default_rng(0)
    switch = rng.uniform(-0.01, 0.01, (256, 3))
    left = rng.uniform(-0.01, 0.01, (256, 3)) + [0.3, 0.0, 0.0]
    right = rng.uniform(-0.01, 0.01, (256, 3)) + [0.0, 0.1, 0.0]
    brute = min(np.linalg.norm(s - f) for s in switch for f in np.vstack([left, right]))
    assert finger_to_switch_distance(switch, left, right) == pytest.approx(brute)
    assert finger_to_switch_distance(switch, left) > finger_to_switch_distance(switch, right)
    touching = np.vstack([right, switch[:1]])
    assert finger_to_switch_distance(switch, left, touching) == 0.0


@pytest.mark.parametrize(
    ("distance", "diff", "last"),
    [(0.5, 1.4, 1.4), (0.0, 1.4, 1.4), (0.05, 1.0, 1.2), (0.05, 1.2, 1.0), (0.02, 0.0, 0.1), (0.2, 0.3, 0.3)],
)
def test_turn_faucet_reward_matches_maniskill2(distance: float, diff: float, last: float) -> None:
    reward, kept = turn_faucet_reward(distance, diff, last, success=False)
    assert reward == pytest.approx(_reference_reward(distance, diff, last, False))
    assert kept == diff


def test_turning_towards_the_target_pays_and_away_costs() -> None:
    still, _ = turn_faucet_reward(0.1, 1.0, 1.0, success=False)
    towards, _ = turn_faucet_reward(0.1, 0.9, 1.0, success=False)
    away, _ = turn_faucet_reward(0.1, 1.1, 1.0, success=False)
    assert towards > still > away
    # Reaching pays at most 1 and progress at most 3 (at the target); the turning term is within +-5.
    assert turn_faucet_reward(0.0, 0.0, 0.0, success=False)[0] == pytest.approx(4.0)
    assert turn_faucet_reward(np.inf, 1.0, 1.0, success=False)[0] == pytest.approx(3 * (1 - np.tanh(2.0)))


def test_success_pays_ten_and_keeps_the_previous_diff() -> None:
    assert turn_faucet_reward(0.3, -0.1, 0.5, success=True) == (10.0, 0.5)


# ------------------------------------------------------------------------------------------------ #
# The real task on a toy faucet.
# ------------------------------------------------------------------------------------------------ #
TOY_FAUCET_URDF = """<?xml version="1.0"?>
<robot name="toy_faucet">
  <link name="link_1">
    <visual><origin xyz="0 0 0.3"/><geometry><box size="0.5 0.5 0.6"/></geometry></visual>
    <collision><origin xyz="0 0 0.3"/><geometry><box size="0.5 0.5 0.6"/></geometry></collision>
  </link>
  <link name="link_0">
    <visual><origin xyz="-0.4 0 0.05"/><geometry><box size="0.8 0.15 0.1"/></geometry></visual>
    <collision><origin xyz="-0.4 0 0.05"/><geometry><box size="0.8 0.15 0.1"/></geometry></collision>
  </link>
  <joint name="joint_0" type="revolute">
    <parent link="link_1"/><child link="link_0"/>
    <origin xyz="0 0 0.6"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="{upper}" effort="10" velocity="10"/>
  </joint>
</robot>
"""
TOY_UPPER_LIMIT = 1.5


def _settings() -> EnvSettings:
    return EnvSettings(task="maniskill:TurnFaucet", action_repeat=1, time_limit=100, options={})


def _use_asset_dir(monkeypatch: pytest.MonkeyPatch, root: Path) -> None:
    import mani_skill

    monkeypatch.setattr(mani_skill, "ASSET_DIR", root)


def test_a_model_directory_without_its_urdf_says_how_to_get_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "partnet_mobility" / "dataset" / "5021").mkdir(parents=True)
    _use_asset_dir(monkeypatch, tmp_path)
    with pytest.raises(ManiSkillSetupError, match="no mobility_cvx.urdf.*download_asset partnet_mobility_faucet"):
        make_env(_settings(), seed=0)


@pytest.mark.slow
def test_turn_faucet_steps_a_toy_faucet_end_to_end(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    model_dir = tmp_path / "partnet_mobility" / "dataset" / "5021"
    model_dir.mkdir(parents=True)
    (model_dir / "mobility_cvx.urdf").write_text(TOY_FAUCET_URDF.format(upper=TOY_UPPER_LIMIT))
    _use_asset_dir(monkeypatch, tmp_path)

    env = make_env(_settings(), seed=0)
    observation, _ = env.reset(seed=0)
    assert observation.shape == (3, 64, 64) and observation.dtype == np.uint8 and env.action_dim == 7
    task = env.env.env
    np.testing.assert_allclose(task.faucet.pose.p[0].numpy(), [0.1, 0.0, 0.0], atol=1e-6)
    assert task.switch_link.name.endswith("link_0")
    assert (task.start_angle, task.target_angle) == pytest.approx((0.0, 0.9 * TOY_UPPER_LIMIT))
    assert task.switch_angle() == pytest.approx(0.0)
    # The faucet is in RePo's camera view (its links show in the segmentation), in front of the background.
    segmentation = task.sensor_frames()["segmentation"][0, ..., 0].numpy()
    faucet_ids = [int(link.per_scene_id[0]) for link in task.faucet.links]
    assert np.isin(segmentation, faucet_ids).sum() > 20

    def step_and_check(expect_success: bool) -> float:
        last = task._last_angle_diff
        _, reward, terminated, truncated, info = env.step(np.zeros(7))
        assert info["success"] is expect_success and not terminated and not truncated
        diff = task.target_angle - task.switch_angle()
        expected = _reference_reward(task.finger_distance(), diff, last, expect_success)
        assert reward == pytest.approx(expected, abs=1e-4)
        return reward

    still = step_and_check(False)
    assert 0.0 < still < 1.1  # fingers ~9 cm from the lever, nothing turned yet
    # Turn the lever half way between steps: progress and turning terms pay.
    task.faucet.set_qpos(task.faucet.qpos * 0 + 0.5 * task.target_angle)
    task.faucet.set_qvel(task.faucet.qvel * 0)
    assert step_and_check(False) > still + 3.0
    # Past the target: success, reward 10, and the episode does not end.
    task.faucet.set_qpos(task.faucet.qpos * 0 + task.target_angle + 0.05)
    task.faucet.set_qvel(task.faucet.qvel * 0)
    assert step_and_check(True) == pytest.approx(10.0)
    # A reset puts the lever back at rest at its start angle.
    env.reset(seed=1)
    assert task.switch_angle() == pytest.approx(0.0) and float(task.faucet.qvel.abs().max()) == 0.0
    assert step_and_check(False) < 1.1
    env.close()
