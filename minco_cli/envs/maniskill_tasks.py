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

TurnFaucet (RePo's ``TurnFaucetMatterport``, a subclass of ManiSkill2's ``TurnFaucetEnv`` built with
``model_ids="5021"``). RePo overrides only the robot's and the faucet's initial poses, the ground and
arena, the camera pose and ``get_done``; everything else is ManiSkill2's own TurnFaucet
(``mani_skill2/envs/misc/turn_faucet.py`` of v0.4, whose ``reset(reconfigure=...)`` RePo's wrapper
calls; v0.5 differs only in the random generator that draws the surface points), read there and
kept here. ManiSkill3's ``TurnFaucet-v1`` is no help: it has a table, random models
and poses, 100 Hz simulation and no dense reward.

- Robot: Panda, base at (-0.615, 0, 0.05) as for the cubes, but reset to RePo's ``QPOS_HIGH``
  (0, pi/8, 0, -5pi/8, 0, 3pi/4, pi/4), gripper open (0.04, 0.04): the hand above the faucet; no
  noise (ManiSkill2's own 0.02 joint noise and (-0.56, 0, 0) base are overridden).
- Faucet: PartNet-Mobility model 5021, ``mobility_cvx.urdf`` loaded with a fixed root link,
  several convex collision pieces per mesh file, the metadata's scale 0.18195 (from ManiSkill's
  ``info_faucet_train.json``), density 8000 (the metadata gives none), friction 1.0 static and
  dynamic and restitution 0 (ManiSkill2's scene defaults; ManiSkill3's default material is 0.3),
  rendered grey ``hex2rgba("#AAAAAA")`` (gamma-corrected, about 0.41), metallic 1, roughness 0.4.
  Root at (0.1, 0, 0), unrotated, on every reset: RePo's pose replaces ManiSkill2's random xy in
  [-0.05, 0.05], random yaw in [-pi/12, pi/12] *and* its height, so the model's offset (0.0588 +
  0.01 clearance) is not applied and the bottom 6 cm of the model sit below the invisible ground
  (the root is fixed, so this changes nothing physically).
- Joints: every active joint friction 1.0 and a drive of stiffness 0, damping 10; the switch
  joint (of the link the metadata marks "switch": ``link_0`` for 5021, the only one, so the
  per-episode random choice among switches is fixed) then friction 0.1 and damping 2.0.
  SAPIEN 2's ``set_drive_property(stiffness, damping)`` and SAPIEN 3's ``set_drive_properties``
  take the same units: no conversion.
- Angles (the goal): start angle = the switch joint's lower limit (0 if unbounded), target angle =
  lower + 0.9 (upper - lower) (pi/2 if the upper limit is unbounded). Each reset puts the faucet
  at the qpos it had when loaded with the switch at the start angle. ManiSkill2 rebuilt the scene
  on every RePo reset, so all joint velocities started at zero: they are zeroed here too.
- Success: ``target angle - switch angle < 0``; it does not end the episode.
- Dense reward (ManiSkill2's, unnormalised, at most 10): 10 on success; otherwise
  ``1 - tanh(5 d) + 3 (1 - tanh(2 max(diff, 0))) + 5 t`` with ``d`` the smallest distance between
  256 points sampled on the switch link's collision surface and 256 on each finger's
  (``panda_leftfinger``, ``panda_rightfinger``; the three samples are drawn once per episode,
  each seeded with the episode's seed, in the links' frames, and moved with the links),
  ``diff = target - angle``, and with ``delta = diff - previous diff``: ``t = -tanh(2 delta)``
  while ``diff > 0``, else ``t = tanh(2 delta)`` (so, as in ManiSkill2, a step that lands exactly
  on the target, diff = 0, is charged for having turned towards it). The previous diff starts at the reset's and is updated on every step
  that is *not* a success: the success branch returns before updating it, as ManiSkill2's does.
  The contact bonus in ManiSkill2's source is commented out, so contacts play no part.
- Camera, control, 500/20 Hz simulation, invisible ground, arena and 100-step episodes: as for the
  cubes (TurnFaucet's own ManiSkill2 camera, ``look_at((-0.4, 0, 0.3), (0, 0, 0.1))``, was replaced
  by RePo's pose, with the same field of view pi/2, near 0.01 and far 10).

The fingers' collision boxes in ManiSkill3's ``panda_v2.urdf`` are those of ManiSkill2's (compared
line by line), so the finger surfaces sampled are the same shapes. The state observations
ManiSkill2 offered (joint axis, link position, angle to go) are not kept: the suite gives pixels.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sapien
import torch
import trimesh
import trimesh.sample
from dm_control.utils.rewards import tolerance
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.envs.tasks.tabletop.pick_cube import PickCubeEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.building import actors
from mani_skill.utils.geometry.trimesh_utils import get_component_mesh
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

# TurnFaucet (RePo's TurnFaucetMatterport over ManiSkill2's TurnFaucetEnv).
FAUCET_ARM_QPOS = (0.0, np.pi / 8, 0.0, -np.pi * 5 / 8, 0.0, np.pi * 6 / 8, np.pi / 4, 0.04, 0.04)
FAUCET_POSITION = (0.1, 0.0, 0.0)
FAUCET_DEFAULT_DENSITY = 8e3
FAUCET_FRICTION = 1.0  # ManiSkill2's default static and dynamic friction
FAUCET_COLOR = "#AAAAAA"
JOINT_FRICTION, JOINT_DAMPING = 1.0, 10.0
SWITCH_FRICTION, SWITCH_DAMPING = 0.1, 2.0
TARGET_FRACTION = 0.9  # of the switch's range
UNBOUNDED_TARGET_ANGLE = np.pi / 2
SURFACE_POINTS = 256
SUCCESS_REWARD = 10.0


# --------------------------------------------------------------------------------------------- #
# TurnFaucet's reward and goal as pure functions (no simulator needed).
# --------------------------------------------------------------------------------------------- #
def switch_angles(lower: float, upper: float) -> tuple[float, float]:
    """(start angle, target angle) of a switch joint with limits [lower, upper] (either may be inf)."""
    start = 0.0 if np.isinf(lower) else float(lower)
    target = UNBOUNDED_TARGET_ANGLE if np.isinf(upper) else float(lower + (upper - lower) * TARGET_FRACTION)
    return start, target


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 3) given in a frame, expressed in the world by that frame's 4x4 pose ``matrix``."""
    matrix = np.asarray(matrix, dtype=np.float64)
    return np.asarray(points, dtype=np.float64) @ matrix[:3, :3].T + matrix[:3, 3]


def finger_to_switch_distance(switch_points: np.ndarray, *finger_points: np.ndarray) -> float:
    """Smallest distance between any switch point (N, 3) and any point of the fingers' clouds."""
    switch = np.asarray(switch_points, dtype=np.float64)
    nearest = np.inf
    for cloud in finger_points:
        gaps = switch[:, None, :] - np.asarray(cloud, dtype=np.float64)[None, :, :]
        nearest = min(nearest, float(np.sqrt(np.min(np.sum(gaps * gaps, axis=-1)))))
    return nearest


def turn_faucet_reward(
    distance: float, angle_diff: float, last_angle_diff: float, success: bool
) -> tuple[float, float]:
    """ManiSkill2's TurnFaucet dense reward and the previous-diff to keep for the next step.

    ``distance``: fingers to switch; ``angle_diff``: target angle minus switch angle now;
    ``last_angle_diff``: the same one step earlier (at reset on the first step).
    """
    if success:
        return SUCCESS_REWARD, last_angle_diff  # ManiSkill2 returns before updating it
    reach = 1.0 - np.tanh(distance * 5.0)
    progress = 3.0 * (1.0 - np.tanh(max(angle_diff, 0.0) * 2.0))
    delta = angle_diff - last_angle_diff
    turning = -np.tanh(delta * 2.0) if angle_diff > 0 else np.tanh(delta * 2.0)
    return float(reach + progress + 5.0 * turning), angle_diff


def _surface_points(mesh: trimesh.Trimesh, seed: int) -> np.ndarray:
    """ManiSkill2's sample of a link's collision surface: 256 points, seeded with the episode's seed."""
    return trimesh.sample.sample_surface(mesh, SURFACE_POINTS, seed=seed)[0]


# --------------------------------------------------------------------------------------------- #
# Scene pieces every RePo task shares.
# --------------------------------------------------------------------------------------------- #
class RePoSceneMixin:
    """RePo's simulation rate, camera, robot base, invisible ground and ``.glb`` arena."""

    scene: Any
    _hidden_objects: list
    _get_obs_sensor_data: Any  # provided by ManiSkill's BaseEnv, which every task also derives from

    def _setup_repo(self, arena_paths: tuple[str, ...], arena_seed: int, image_size: int) -> None:
        self._arena_paths = arena_paths
        self._image_size = image_size
        self._arena_rng = np.random.default_rng(arena_seed)

    @property
    def _default_sim_config(self) -> SimConfig:
        return SimConfig(sim_freq=SIM_FREQ, control_freq=CONTROL_FREQ)

    @property
    def _default_sensor_configs(self) -> list[CameraConfig]:
        pose = sapien_utils.look_at(eye=CAMERA_EYE, target=CAMERA_TARGET)
        size = self._image_size
        return [CameraConfig("base_camera", pose, size, size, np.pi / 2, 0.01, 10)]

    def _load_agent(self, options: dict) -> None:
        BaseEnv._load_agent(self, options, sapien.Pose(p=BASE_POSITION))

    def _load_ground(self) -> None:
        ground = self.scene.create_actor_builder()
        # A plane's normal is its local x axis: turn it to +z. Collision only: the ground is invisible.
        ground.add_plane_collision(sapien.Pose(q=[0.7071068, 0, -0.7071068, 0]))
        ground.initial_pose = sapien.Pose()
        self.ground = ground.build_static(name="ground")

    def _load_arena_if_any(self) -> None:
        if self._arena_paths:
            self._load_arena(self._arena_paths[int(self._arena_rng.integers(len(self._arena_paths)))])

    def _load_arena(self, path: str) -> None:
        builder = self.scene.create_actor_builder()
        builder.add_visual_from_file(path, pose=sapien.Pose(q=list(ARENA_VISUAL_QUATERNION)))
        builder.initial_pose = sapien.Pose(p=ARENA_POSITION)
        self.arena = builder.build_static(name="arena")

    def get_obs(self, info: dict | None = None, unflattened: bool = False) -> dict:
        # The suite renders on request (sensor_frames), not on every step.
        return {}

    def sensor_frames(self) -> dict[str, torch.Tensor]:
        """The base camera's textures for the current state (rgb, segmentation if configured)."""
        return self._get_obs_sensor_data()["base_camera"]


class RePoCubeEnv(RePoSceneMixin, PickCubeEnv):
    """Shared scene, initial state and reward terms of RePo's cube tasks."""

    goal_position: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __init__(
        self, *args: Any, arena_paths: tuple[str, ...] = (), arena_seed: int = 0, image_size: int = 64, **kwargs: Any
    ) -> None:
        self._setup_repo(arena_paths, arena_seed, image_size)
        super().__init__(*args, robot_uids="panda", robot_init_qpos_noise=0.0, **kwargs)

    def _load_scene(self, options: dict) -> None:
        self._load_ground()
        self.cube = actors.build_cube(
            self.scene, half_size=CUBE_HALF_SIZE, color=[1, 0, 0, 1], name="cube",
            initial_pose=sapien.Pose(p=[0, 0, CUBE_HALF_SIZE]),
        )
        self.goal_site = actors.build_sphere(
            self.scene, radius=GOAL_THRESHOLD, color=[0, 1, 0, 1], name="goal_site",
            body_type="kinematic", add_collision=False, initial_pose=sapien.Pose(),
        )
        self._hidden_objects.append(self.goal_site)
        self._load_arena_if_any()

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict) -> None:
        with torch.device(self.device):
            self.agent.reset(torch.tensor(ARM_QPOS, dtype=torch.float32))
            self.agent.robot.set_pose(sapien.Pose(p=BASE_POSITION))
            self.cube.set_pose(Pose.create_from_pq(p=torch.tensor([[0.0, 0.0, CUBE_HALF_SIZE]])))
            self.goal_site.set_pose(Pose.create_from_pq(p=torch.tensor([self.goal_position])))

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


class TurnFaucetRePo(RePoSceneMixin, BaseEnv):
    """RePo's TurnFaucetMatterport: turn the faucet's switch past 90% of its range."""

    SUPPORTED_ROBOTS = ["panda"]

    def __init__(
        self,
        *args: Any,
        faucet_urdf: str,
        faucet_info: dict[str, Any],
        arena_paths: tuple[str, ...] = (),
        arena_seed: int = 0,
        image_size: int = 64,
        **kwargs: Any,
    ) -> None:
        self._setup_repo(arena_paths, arena_seed, image_size)
        self._faucet_urdf = str(faucet_urdf)
        self._faucet_info = faucet_info
        self._switch_names = [name for name, _, role in faucet_info["semantics"] if role == "switch"]
        if not self._switch_names:
            raise ValueError(f"faucet metadata names no switch link: {faucet_info['semantics']}")
        super().__init__(*args, robot_uids="panda", **kwargs)

    def _load_scene(self, options: dict) -> None:
        self._load_ground()
        self.faucet = self._load_faucet()
        self._initial_faucet_qpos = self.faucet.qpos[0].clone()
        active_names = [joint.name for joint in self.faucet.active_joints]
        for joint in self.faucet.active_joints:
            joint.set_friction(JOINT_FRICTION)
            joint.set_drive_properties(0.0, JOINT_DAMPING)
        self._switch_links = [self.faucet.links_map[name] for name in self._switch_names]
        self._switch_indices = [active_names.index(link.joint.name) for link in self._switch_links]
        for link in self._switch_links:
            link.joint.set_friction(SWITCH_FRICTION)
            link.joint.set_drive_properties(0.0, SWITCH_DAMPING)
        # Collision surfaces in each link's own frame, sampled anew each episode.
        self._switch_meshes = [self._link_mesh(link) for link in self._switch_links]
        self._finger_meshes = [self._link_mesh(self.agent.finger1_link), self._link_mesh(self.agent.finger2_link)]
        self._load_arena_if_any()

    def _load_faucet(self) -> Any:
        loader = self.scene.create_urdf_loader()
        loader.fix_root_link = True
        loader.scale = float(self._faucet_info["scale"])
        loader.load_multiple_collisions_from_file = True
        material = dict(static_friction=FAUCET_FRICTION, dynamic_friction=FAUCET_FRICTION, restitution=0.0)
        density = float(self._faucet_info.get("density", FAUCET_DEFAULT_DENSITY))
        sapien_utils.apply_urdf_config(loader, sapien_utils.parse_urdf_config(dict(material=material, density=density)))
        builder = loader.parse(self._faucet_urdf)["articulation_builders"][0]
        builder.initial_pose = sapien.Pose(p=FAUCET_POSITION)
        faucet = builder.build(name="faucet")
        color = sapien_utils.hex2rgba(FAUCET_COLOR)
        sapien_utils.set_articulation_render_material(faucet._objs[0], color=color, metallic=1.0, roughness=0.4)
        return faucet

    @staticmethod
    def _link_mesh(link: Any) -> trimesh.Trimesh:
        mesh = get_component_mesh(link._objs[0], to_world_frame=False)
        if mesh is None:
            raise ValueError(f"link {link.name!r} has no collision shapes to measure distances from")
        return mesh

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict) -> None:
        with torch.device(self.device):
            self.agent.reset(torch.tensor(FAUCET_ARM_QPOS, dtype=torch.float32))
            self.agent.robot.set_pose(sapien.Pose(p=BASE_POSITION))
            self.faucet.set_pose(sapien.Pose(p=FAUCET_POSITION))
            choice = int(self._episode_rng.randint(len(self._switch_links)))  # always 0 for model 5021
            self.switch_link = self._switch_links[choice]
            self._switch_index = self._switch_indices[choice]
            lower, upper = (float(v) for v in self.switch_link.joint.get_limits()[0])
            self.start_angle, self.target_angle = switch_angles(lower, upper)
            qpos = self._initial_faucet_qpos.clone()
            qpos[self._switch_index] = self.start_angle
            self.faucet.set_qpos(qpos[None])
            self.faucet.set_qvel(torch.zeros_like(qpos)[None])
            seed = int(self._episode_seed[0])
            self._switch_points = _surface_points(self._switch_meshes[choice], seed)
            self._finger_points = [_surface_points(mesh, seed) for mesh in self._finger_meshes]
            self._last_angle_diff = self.target_angle - self.switch_angle()

    def switch_angle(self) -> float:
        """The target switch joint's angle now."""
        return float(self.faucet.qpos[0, self._switch_index])

    def finger_distance(self) -> float:
        """Smallest distance between the switch's and the fingers' sampled surfaces, in the world."""

        def world(link: Any, points: np.ndarray) -> np.ndarray:
            return transform_points(link.pose.to_transformation_matrix()[0].cpu().numpy(), points)

        fingers = (self.agent.finger1_link, self.agent.finger2_link)
        clouds = [world(link, points) for link, points in zip(fingers, self._finger_points)]
        return finger_to_switch_distance(world(self.switch_link, self._switch_points), *clouds)

    def evaluate(self) -> dict[str, torch.Tensor]:
        angle_dist = self.target_angle - self.switch_angle()
        return {"success": torch.tensor([angle_dist < 0]), "angle_dist": torch.tensor([angle_dist])}

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        angle_diff = self.target_angle - self.switch_angle()
        success = bool(info["success"][0])
        distance = 0.0 if success else self.finger_distance()
        reward, self._last_angle_diff = turn_faucet_reward(distance, angle_diff, self._last_angle_diff, success)
        return torch.tensor([reward], dtype=torch.float32)

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        return self.compute_dense_reward(obs, action, info) / SUCCESS_REWARD


TASK_CLASSES: dict[str, type[BaseEnv]] = {
    "PushCube": PushCubeRePo, "LiftCube": LiftCubeRePo, "TurnFaucet": TurnFaucetRePo,
}
