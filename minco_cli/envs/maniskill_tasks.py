"""RePo's Realistic ManiSkill tasks, ported from ManiSkill2 to ManiSkill3 (imported lazily).

Definitions read off RePo's ``environments/maniskill.py`` (ManiSkill2 ``PickCubeEnv``/``LiftCubeEnv``
subclasses) and kept here:

- Robot: Panda, base at (-0.615, 0, 0.05) (raised 5 cm over ManiSkill's default), reset to the
  fixed joint configuration (0, pi/4, 0, -5pi/8, 0, 7pi/8, pi/4) with the gripper open (0.04, 0.04);
  no initial-pose noise.
- Cube: half size 0.02, always at (0, 0, 0.02), unrotated. Goal (hidden from the camera):
  PushCube (0.2, 0.2, 0.0), LiftCube (0, 0, 0.3); goal threshold 0.025.
- Ground: a collision plane at z = 0 that is not rendered; no table.
- Arena (``protocol: repo``): a ``.glb`` household scan added as a static visual with the local
  rotation quaternion (w, x, y, z) = (0, 0, 0, 1) and the actor at (0, 0, -0.8), as RePo placed
  Matterport scans; with several files one is drawn per reset, as their ``reset(reconfigure=True)``
  redrew ``random.choice`` of the scans each episode.
- Camera: "base_camera" at ``look_at(eye=(0.2, -0.4, 0.4), target=(0, 0, 0.3))``, field of view pi/2,
  near 0.01, far 10 (ManiSkill2 PickCube's, whose pose RePo replaced), rendered at 64x64.
- Control: ``pd_ee_delta_pose`` (7-D, normalised to [-1, 1]), simulation at 500 Hz and control at
  20 Hz (ManiSkill2's defaults; ManiSkill3 defaults to 100 Hz simulation).
- Episodes: 100 control steps, never ended on success (their ``get_done`` returns False).
- Rewards (dense, dm-control ``tolerance``): reaching ``tolerance(|tcp - cube|, (0, 0.02),
  margin=|cube0 - base0|, long_tail)``; +0.5 gripping ``tolerance(finger gap, (0, 0.04),
  margin=0.02, linear)`` once the TCP is within 0.02 of the cube; and, only while the cube is
  grasped (contact angle <= 30 degrees): PushCube +5 ``tolerance(|goal - cube|, (0, 0.025),
  margin=|goal - cube0|, linear)``; LiftCube +5 ``tolerance(|goal_z - cube_z|, (0, 0.025),
  margin=goal_z - cube0_z, linear)``. Note that PushCube only rewards pushing a *grasped* cube.
- Success: PushCube as ManiSkill2 PickCube (cube within 0.025 of the goal and arm joint speeds
  <= 0.2); LiftCube as ManiSkill2 LiftCube (cube centre at or above 0.2 + 0.02, arm static), which
  ignores the goal height 0.3 the reward uses.

Port differences: ManiSkill2 counted a grasp from a contact impulse above 1e-6 per 2 ms step;
ManiSkill3 measures contact force, so the threshold is 1e-6 / 0.002 s = 5e-4 N.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sapien
import torch
from dm_control.utils.rewards import tolerance
from mani_skill.envs.tasks.tabletop.pick_cube import PickCubeEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.building import actors
from mani_skill.utils.structs.pose import Pose
from mani_skill.utils.structs.types import SimConfig

ARM_QPOS = (0.0, np.pi / 4, 0.0, -np.pi * 5 / 8, 0.0, np.pi * 7 / 8, np.pi / 4, 0.04, 0.04)
BASE_POSITION = (-0.615, 0.0, 0.05)
CUBE_HALF_SIZE = 0.02
GOAL_THRESHOLD = 0.025
LIFT_SUCCESS_HEIGHT = 0.2
CAMERA_EYE = (0.2, -0.4, 0.4)
CAMERA_TARGET = (0.0, 0.0, 0.3)
ARENA_VISUAL_QUATERNION = (0.0, 0.0, 0.0, 1.0)
ARENA_POSITION = (0.0, 0.0, -0.8)
GRASP_MIN_FORCE = 1e-6 / 0.002
GRASP_MAX_ANGLE = 30
SIM_FREQ = 500
CONTROL_FREQ = 20
# Ids the embedded-default compositor treats as background: nothing drawn (0) and the ground.
EMPTY_SEGMENTATION_ID = 0


class RePoCubeEnv(PickCubeEnv):
    """Shared scene, initial state and reward terms of RePo's cube tasks."""

    goal_position: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __init__(
        self, *args: Any, arena_paths: tuple[str, ...] = (), arena_seed: int = 0, image_size: int = 64, **kwargs: Any
    ) -> None:
        self._arena_paths = arena_paths
        self._image_size = image_size
        self._arena_rng = np.random.default_rng(arena_seed)
        super().__init__(*args, robot_uids="panda", robot_init_qpos_noise=0.0, **kwargs)

    @property
    def _default_sim_config(self) -> SimConfig:
        return SimConfig(sim_freq=SIM_FREQ, control_freq=CONTROL_FREQ)

    @property
    def _default_sensor_configs(self) -> list[CameraConfig]:
        pose = sapien_utils.look_at(eye=CAMERA_EYE, target=CAMERA_TARGET)
        size = self._image_size
        return [CameraConfig("base_camera", pose, size, size, np.pi / 2, 0.01, 10)]

    def _load_agent(self, options: dict) -> None:
        super(PickCubeEnv, self)._load_agent(options, sapien.Pose(p=BASE_POSITION))

    def _load_scene(self, options: dict) -> None:
        ground = self.scene.create_actor_builder()
        # A plane's normal is its local x axis: turn it to +z. Collision only: the ground is invisible.
        ground.add_plane_collision(sapien.Pose(q=[0.7071068, 0, -0.7071068, 0]))
        ground.initial_pose = sapien.Pose()
        self.ground = ground.build_static(name="ground")
        self.cube = actors.build_cube(
            self.scene, half_size=CUBE_HALF_SIZE, color=[1, 0, 0, 1], name="cube",
            initial_pose=sapien.Pose(p=[0, 0, CUBE_HALF_SIZE]),
        )
        self.goal_site = actors.build_sphere(
            self.scene, radius=GOAL_THRESHOLD, color=[0, 1, 0, 1], name="goal_site",
            body_type="kinematic", add_collision=False, initial_pose=sapien.Pose(),
        )
        self._hidden_objects.append(self.goal_site)
        if self._arena_paths:
            self._load_arena(self._arena_paths[int(self._arena_rng.integers(len(self._arena_paths)))])

    def _load_arena(self, path: str) -> None:
        builder = self.scene.create_actor_builder()
        builder.add_visual_from_file(path, pose=sapien.Pose(q=list(ARENA_VISUAL_QUATERNION)))
        builder.initial_pose = sapien.Pose(p=ARENA_POSITION)
        self.arena = builder.build_static(name="arena")

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict) -> None:
        with torch.device(self.device):
            self.agent.reset(torch.tensor(ARM_QPOS, dtype=torch.float32))
            self.agent.robot.set_pose(sapien.Pose(p=BASE_POSITION))
            self.cube.set_pose(Pose.create_from_pq(p=torch.tensor([[0.0, 0.0, CUBE_HALF_SIZE]])))
            self.goal_site.set_pose(Pose.create_from_pq(p=torch.tensor([self.goal_position])))

    def get_obs(self, info: dict | None = None, unflattened: bool = False) -> dict:
        # The suite renders on request (sensor_frames), not on every step.
        return {}

    def sensor_frames(self) -> dict[str, torch.Tensor]:
        """The base camera's textures for the current state (rgb, segmentation if configured)."""
        return self._get_obs_sensor_data()["base_camera"]

    def is_grasped(self) -> bool:
        return bool(self.agent.is_grasping(self.cube, min_force=GRASP_MIN_FORCE, max_angle=GRASP_MAX_ANGLE)[0])

    def _distances(self) -> dict[str, float]:
        cube = self.cube.pose.p[0].cpu().numpy()
        tcp = self.agent.tcp_pose.p[0].cpu().numpy()
        fingers = self.agent.finger1_link.pose.p[0] - self.agent.finger2_link.pose.p[0]
        return {
            "tcp_to_cube": float(np.linalg.norm(cube - tcp)),
            "finger_gap": float(torch.linalg.norm(fingers)),
            "cube_to_goal": float(np.linalg.norm(np.asarray(self.goal_position) - cube)),
            "cube_to_goal_z": float(abs(self.goal_position[2] - cube[2])),
        }

    def _reach_and_grip_reward(self, distances: dict[str, float]) -> float:
        initial_gap = np.linalg.norm(np.array([0.0, 0.0, CUBE_HALF_SIZE]) - np.asarray(BASE_POSITION))
        reward = float(tolerance(distances["tcp_to_cube"], bounds=(0, CUBE_HALF_SIZE), margin=initial_gap, sigmoid="long_tail"))
        if distances["tcp_to_cube"] < CUBE_HALF_SIZE:
            reward += 0.5 * float(
                tolerance(distances["finger_gap"], bounds=(0, 2 * CUBE_HALF_SIZE), margin=CUBE_HALF_SIZE, sigmoid="linear")
            )
        return reward

    def task_reward(self, distances: dict[str, float]) -> float:
        """The task's term, paid while the cube is grasped."""
        raise NotImplementedError

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        distances = self._distances()
        reward = self._reach_and_grip_reward(distances)
        if self.is_grasped():
            reward += 5.0 * self.task_reward(distances)
        return torch.tensor([reward], dtype=torch.float32)

    def robot_static(self) -> torch.Tensor:
        return self.agent.is_static(0.2)


class PushCubeRePo(RePoCubeEnv):
    """RePo's PushCubeMatterport: bring the cube to a fixed goal on the ground."""

    goal_position = (0.2, 0.2, 0.0)

    def task_reward(self, distances: dict[str, float]) -> float:
        initial = float(np.linalg.norm(np.asarray(self.goal_position) - np.array([0.0, 0.0, CUBE_HALF_SIZE])))
        return float(tolerance(distances["cube_to_goal"], bounds=(0, GOAL_THRESHOLD), margin=initial, sigmoid="linear"))

    def evaluate(self) -> dict[str, torch.Tensor]:
        goal = torch.tensor([self.goal_position], device=self.device)
        placed = torch.linalg.norm(goal - self.cube.pose.p, axis=1) <= GOAL_THRESHOLD
        return {"success": placed & self.robot_static(), "is_obj_placed": placed}


class LiftCubeRePo(RePoCubeEnv):
    """RePo's LiftCubeMatterport: lift the cube towards a fixed height."""

    goal_position = (0.0, 0.0, 0.3)

    def task_reward(self, distances: dict[str, float]) -> float:
        margin = self.goal_position[2] - CUBE_HALF_SIZE
        return float(tolerance(distances["cube_to_goal_z"], bounds=(0, GOAL_THRESHOLD), margin=margin, sigmoid="linear"))

    def evaluate(self) -> dict[str, torch.Tensor]:
        lifted = self.cube.pose.p[:, 2] >= LIFT_SUCCESS_HEIGHT + CUBE_HALF_SIZE
        return {"success": lifted & self.robot_static(), "is_obj_placed": lifted}


TASK_CLASSES: dict[str, type[RePoCubeEnv]] = {"PushCube": PushCubeRePo, "LiftCube": LiftCubeRePo}
