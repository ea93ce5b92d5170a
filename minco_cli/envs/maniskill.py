"""``maniskill:<task>``: Realistic ManiSkill (RePo's tasks, ported to ManiSkill3 / SAPIEN 3).

Tasks: PushCube, LiftCube (no downloads needed) and TurnFaucet, which needs PartNet-Mobility's
faucet model 5021: ``partnet_mobility/dataset/5021/mobility_cvx.urdf`` (or ``mobility_fixed.urdf``)
under ManiSkill's asset directory (``MS_ASSET_DIR``), fetched with ``python -m
mani_skill.utils.download_asset partnet_mobility_faucet``; without it ``make`` stops with an error
saying so. Its scale and switch link come from the metadata shipped with mani-skill. Their
definitions (fixed initial poses and goals, dense rewards, camera, 100-step episodes that do not
end on success) are documented in :mod:`minco_cli.envs.maniskill_tasks`. RePo used no action
repeat and 100-step episodes: set ``env.action_repeat: 1`` and ``env.time_limit: 100`` in a
recipe to reproduce them (the suite does not override the run's settings).

Backgrounds (option ``protocol``):

- ``composite`` (default, runs out of the box): the frames of ``EnvSettings.videos`` (colour;
  eval envs use ``eval_videos`` when set), or the procedural pattern when no videos are set, are
  written wherever ManiSkill's segmentation shows nothing or the (invisible) ground, i.e. behind
  the robot, the cube or the faucet. One frame per step, as in Distracted DMC. Not RePo's
  protocol: theirs is a 3D scan around the workspace, with parallax and lighting that a flat
  video lacks.
- ``repo``: RePo's protocol, a household scan (Matterport3D or ReplicaCAD ``.glb``, which need a
  licence and are not shipped) given by option ``scene`` (a file, directory or glob of ``.glb``),
  loaded as a static visual arena; with several files one is drawn per reset.

``info["success"]`` is the task's success flag. SAPIEN renders on the CPU through Mesa's lavapipe
Vulkan driver (``scripts/install-system-deps.sh``) and needs ``XDG_RUNTIME_DIR``: when it is unset
a private directory under /tmp is created and used before SAPIEN is imported.
"""

from __future__ import annotations

import glob
import json
import os
import stat
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .base import EnvSettings, Mode
from .options import EnvOptionError, OptionSpec, resolve_options
from .videos import FrameBank, procedural_frame_bank, video_frame_bank

TASKS = ("PushCube", "LiftCube", "TurnFaucet")
PROTOCOLS = ("composite", "repo")
TURN_FAUCET_MODEL_ID = "5021"  # RePo's faucet
# ManiSkill2 loaded the convex-decomposed URDF; ManiSkill3's loader also accepts the fixed one.
TURN_FAUCET_URDF_NAMES = ("mobility_cvx.urdf", "mobility_fixed.urdf")

OPTION_SPECS: dict[str, OptionSpec] = {
    "protocol": OptionSpec(str, "composite", PROTOCOLS, "composited video frames or a .glb arena"),
    "scene": OptionSpec(str, None, None, ".glb file, directory or glob for protocol repo"),
    "total_frames": OptionSpec(int, 1000, None, "video frames preloaded (0: all)"),
    "video_seed": OptionSpec(int, None, None, "seed of the video order and start frame"),
}


class ManiSkillSetupError(RuntimeError):
    """ManiSkill cannot run as configured (missing assets, scene files or system libraries)."""


def ensure_xdg_runtime_dir() -> str:
    """Set ``XDG_RUNTIME_DIR`` to a private per-user directory under /tmp when it is unset."""
    current = os.environ.get("XDG_RUNTIME_DIR")
    if current:
        return current
    path = Path(tempfile.gettempdir()) / f"minco-xdg-{os.getuid()}"
    path.mkdir(mode=0o700, exist_ok=True)
    info = path.stat()
    if info.st_uid != os.getuid() or stat.S_IMODE(info.st_mode) != 0o700:
        # Somebody else's directory, or one others can read: make a fresh private one instead.
        path = Path(tempfile.mkdtemp(prefix="minco-xdg-"))
    os.environ["XDG_RUNTIME_DIR"] = str(path)
    return str(path)


def resolve_scene_files(spec: str) -> tuple[str, ...]:
    """The ``.glb`` files a file, directory or glob names; an error naming ``spec`` if none."""
    expanded = os.path.expanduser(spec)
    pattern = os.path.join(expanded, "*.glb") if os.path.isdir(expanded) else expanded
    files = tuple(sorted(p for p in glob.glob(pattern) if os.path.isfile(p)))
    if not files:
        raise ManiSkillSetupError(f"env option 'scene' {spec!r} names no .glb file.")
    return files


def check_turn_faucet_assets() -> Path:
    """The faucet model's URDF; an error with download instructions when it is missing."""
    ensure_xdg_runtime_dir()
    from mani_skill import ASSET_DIR

    model_dir = Path(ASSET_DIR) / "partnet_mobility" / "dataset" / TURN_FAUCET_MODEL_ID
    for name in TURN_FAUCET_URDF_NAMES:
        if (model_dir / name).is_file():
            return model_dir / name
    names = " or ".join(TURN_FAUCET_URDF_NAMES)
    where = f"in {model_dir} (no {names})" if model_dir.is_dir() else f"at {model_dir}"
    raise ManiSkillSetupError(
        f"maniskill:TurnFaucet needs the PartNet-Mobility faucet model {TURN_FAUCET_MODEL_ID}, "
        f"not found {where}. Download it (internet needed, PartNet-Mobility's terms apply) with "
        "`python -m mani_skill.utils.download_asset partnet_mobility_faucet`, or point MS_ASSET_DIR "
        f"at a directory holding partnet_mobility/dataset/{TURN_FAUCET_MODEL_ID}."
    )


def turn_faucet_model_info() -> dict[str, Any]:
    """ManiSkill's metadata of the faucet model (scale, semantics), shipped with the package."""
    from mani_skill import PACKAGE_ASSET_DIR

    path = Path(PACKAGE_ASSET_DIR) / "partnet_mobility" / "meta" / "info_faucet_train.json"
    return json.loads(path.read_text())[TURN_FAUCET_MODEL_ID]


class ManiSkillEnv:
    """One control step of a RePo task, its frame composited or shown in its arena."""

    def __init__(self, task_env: Any, background: FrameBank | None, image_size: int, reconfigure_each_reset: bool) -> None:
        self.env = task_env
        self.background = background
        self._reconfigure = reconfigure_each_reset
        self.action_dim = int(task_env.single_action_space.shape[0])
        self.observation_shape = (3, image_size, image_size)
        self._frame = None if background is None else background.frames[background.position]

    def _advance_background(self) -> None:
        if self.background is not None:
            self._frame = self.background.next_frame()

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        self.env.reset(seed=seed, options={"reconfigure": self._reconfigure})
        self._advance_background()
        return self.render(), {}

    def step(self, action: np.ndarray) -> tuple[float, bool, dict[str, Any]]:
        _, reward, _, _, info = self.env.step(np.asarray(action, dtype=np.float32)[None])
        self._advance_background()
        # RePo's episodes never end on success: only the time limit ends them.
        return float(reward[0]), False, {"success": bool(info["success"][0])}

    def render_undistracted(self) -> np.ndarray:
        """The camera frame without composited background, uint8 (3, H, W)."""
        return self._camera_rgb(self.env.sensor_frames()).transpose(2, 0, 1).copy()

    def background_mask(self, textures: dict[str, Any]) -> np.ndarray:
        """Pixels of the camera textures that show nothing or the invisible ground, (H, W) bool."""
        segmentation = textures["segmentation"][0, ..., 0].cpu().numpy()
        ground_id = int(self.env.ground.per_scene_id[0])
        return np.isin(segmentation, (0, ground_id))

    def render(self) -> np.ndarray:
        textures = self.env.sensor_frames()  # one render gives both rgb and segmentation
        rgb = self._camera_rgb(textures)
        if self._frame is not None:
            mask = self.background_mask(textures)
            rgb[mask] = self._frame[mask]
        return rgb.transpose(2, 0, 1).copy()

    @staticmethod
    def _camera_rgb(textures: dict[str, Any]) -> np.ndarray:
        return textures["rgb"][0].cpu().numpy().copy()

    def state_dict(self) -> dict[str, Any]:
        return {} if self.background is None else self.background.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if self.background is not None and state:
            self.background.load_state_dict(state)

    def close(self) -> None:
        self.env.close()


def _background(settings: EnvSettings, options: dict[str, Any], seed: int, mode: Mode) -> FrameBank:
    rng = np.random.default_rng(seed if options["video_seed"] is None else options["video_seed"])
    spec = settings.eval_videos if mode == "eval" and settings.eval_videos else settings.videos
    if spec is None:
        return procedural_frame_bank(settings.image_size, rng=rng)
    return video_frame_bank(
        spec, settings.image_size, grayscale=False, total_frames=options["total_frames"] or None, rng=rng
    )


def make(task: str, settings: EnvSettings, seed: int, mode: Mode) -> ManiSkillEnv:
    """Build a Realistic ManiSkill task on the CPU (simulation and rendering)."""
    options = resolve_options("maniskill", settings.options, OPTION_SPECS)
    task_kwargs: dict[str, Any] = {}
    if task == "TurnFaucet":
        task_kwargs = {"faucet_urdf": str(check_turn_faucet_assets()), "faucet_info": turn_faucet_model_info()}
    is_repo = options["protocol"] == "repo"
    if is_repo and options["scene"] is None:
        raise EnvOptionError("env option 'scene' (a .glb file, directory or glob) is required by maniskill protocol 'repo'.")
    if not is_repo and options["scene"] is not None:
        raise EnvOptionError("env option 'scene' only applies to maniskill protocol 'repo'.")
    arena_paths = resolve_scene_files(options["scene"]) if is_repo else ()
    ensure_xdg_runtime_dir()
    from .maniskill_tasks import TASK_CLASSES  # heavy: imports SAPIEN and ManiSkill

    task_env = TASK_CLASSES[task](
        obs_mode="rgb" if is_repo else "rgb+segmentation",
        control_mode="pd_ee_delta_pose",
        reward_mode="dense",
        sim_backend="cpu",
        render_backend="cpu",
        arena_paths=arena_paths,
        arena_seed=seed,
        image_size=settings.image_size,
        **task_kwargs,
    )
    task_env.reset(seed=seed)
    background = None if is_repo else _background(settings, options, seed, mode)
    return ManiSkillEnv(task_env, background, settings.image_size, reconfigure_each_reset=len(arena_paths) > 1)
