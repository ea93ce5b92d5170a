"""``dmc_distracted:<domain>-<task>``: DMC with its static background replaced by natural video.

Two protocols (option ``protocol``):

``repo`` (default) reproduces what the paper's authors ran (MInCo's repository, itself RePo's
``environments/dmc.py`` and ``img_sources.py``). Details confirmed in their code:

- Assets: their local copy of the suite (``appearance: repo`` of :mod:`minco_cli.envs.dmc`):
  floor checker blue (``.1 .1 .4``/``.2 .2 .8``, edge marks ``.1 .1 .4``) for cartpole, so the floor
  is replaced; grey (``.1 .1 .1``/``.2 .2 .2``) for cheetah, walker and hopper, so only the skybox is;
  skybox gradient unchanged but its marks black; cartpole's rails ("decoration") recoloured from
  blue to the body colour.
- Mask: ``(B > G) & (B > R)`` on the rendered RGB frame, strict inequalities, per pixel
  (:func:`repo_background_mask`). Anything blue-dominant is replaced, bodies included where they
  happen to be blue-ish, and dark skybox pixels with B == G == R are missed: a flaw kept on purpose.
- Frames: grayscale (the gray value is written to all three channels), 1000 frames preloaded,
  videos taken in a shuffled order (reshuffled when all were used) until 1000 frames are
  collected, resized to 64x64 with ``cv2.resize`` (bilinear).
- Start frame drawn uniformly once at construction and *not* redrawn at reset (their
  ``reset_bg`` is false for ``dmc_distracted``); the video advances one frame per environment
  step and per reset, i.e. two frames per agent step with action repeat 2, and wraps around.
- Evaluation: their eval environment gets a deep copy of the training video source, taken right
  after construction: same frames, same start. Here an eval env uses ``EnvSettings.eval_videos``
  when it is set (a held-out set, our departure, opt-in) and otherwise the training set with the
  same draw as the training env: set ``video_seed`` (default: the env seed) equal for both to get
  the authors' copy exactly.
- Hopper: their local hopper's denser standing reward is on by default (``hopper_dense_reward``).
- Video data: Kinetics-400 ``driving_car`` (users download it); any set of videos works here.

Differences that cannot matter but are recorded: they decoded with scikit-video/ffmpeg's gray
pixel format, here OpenCV decodes and converts with ``COLOR_BGR2GRAY`` (gray values may differ by
a level); their file order came from Python's global ``random`` and the start frame from NumPy's
global state, here both come from ``np.random.default_rng(video_seed)``; their loop skipped the
first file of each shuffle (an index off by one), which only permutes the order; their wrapper
rendered both inner steps of an action repeat and dropped one frame, here only the kept frame is
rendered while the video advances exactly as theirs.

``segmentation`` is the better option beside it: the background mask comes from MuJoCo's
segmentation render (pixels showing the skybox, or any plane geom, i.e. the floor), with stock
dm-control assets and colour frames, so no background pixel is missed and no body pixel is
replaced. Everything else (frame count, start, advance, eval rule) is as in ``repo``.
Hopper's dense reward defaults to off here (dm-control's reward); set it to compare with the paper.

With no ``EnvSettings.videos``, the background is a procedural moving colour pattern
(:func:`~minco_cli.envs.videos.procedural_frame_bank`) so every recipe runs out of the box. It is
*not* the paper's protocol and its numbers are not comparable to the paper's.

Options: ``protocol``, ``total_frames`` (default 1000; 0 = every frame of every video),
``grayscale`` (default: true for repo, false for segmentation), ``video_seed``,
``hopper_dense_reward``, ``fast_render``, ``dm_control_render``, ``camera_id``. ``state_dict()`` carries the video position.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from .base import EnvSettings, Mode
from .dmc import OPTION_SPECS as DMC_OPTION_SPECS
from .dmc import TASKS, DMCEnv, accepts, render_path_option
from .options import EnvOptionError, OptionSpec, resolve_options
from .videos import FrameBank, VideoBackdrop, background_frame_bank

# TASKS and accepts are dmc's: the same tasks, distracted (the suite-module contract).
__all__ = ["TASKS", "DistractedDMC", "accepts", "make", "repo_background_mask"]

PROTOCOLS = ("repo", "segmentation")
REPO_TOTAL_FRAMES = 1000

OPTION_SPECS: dict[str, OptionSpec] = {
    **{name: spec for name, spec in DMC_OPTION_SPECS.items() if name != "appearance"},
    "protocol": OptionSpec(str, "repo", PROTOCOLS, "background mask rule"),
    "total_frames": OptionSpec(int, REPO_TOTAL_FRAMES, None, "frames preloaded (0: all)"),
    "grayscale": OptionSpec(bool, None, None, "grayscale video frames"),
    "video_seed": OptionSpec(int, None, None, "seed of the video order and start frame"),
}


def repo_background_mask(rgb: np.ndarray) -> np.ndarray:
    """The authors' background rule on an (H, W, 3) RGB frame: blue strictly dominant."""
    red, green, blue = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (blue > green) & (blue > red)


class DistractedDMC(VideoBackdrop):
    """A :class:`DMCEnv` whose background pixels show the frames of a :class:`FrameBank`."""

    def __init__(self, env: DMCEnv, background: FrameBank, protocol: str) -> None:
        super().__init__(env, background)
        self.protocol = protocol
        model = env.physics.model
        self._floor_geom_ids = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)

    def background_mask(self, rgb: np.ndarray) -> np.ndarray:
        """Which pixels of the undistracted frame ``rgb`` (H, W, 3) show the background."""
        if self.protocol == "repo":
            return repo_background_mask(rgb)
        assert self.env.renderer is not None  # distracted frames are always camera images
        segmentation = self.env.renderer.render_segmentation()
        object_ids, object_types = segmentation[..., 0], segmentation[..., 1]
        is_floor = (object_types == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(object_ids, self._floor_geom_ids)
        return (object_ids == -1) | is_floor

    def render(self) -> np.ndarray:
        rgb = self.env.render_rgb()
        mask = self.background_mask(rgb)
        # A grayscale frame (H, W, 1) broadcasts its value to the three channels.
        rgb[mask] = np.broadcast_to(self._frame, rgb.shape)[mask]
        return rgb.transpose(2, 0, 1).copy()

    def render_undistracted(self) -> np.ndarray:
        """The same state without the video, uint8 (3, H, W)."""
        return self.env.render()


def resolve_distracted_options(options: dict[str, Any]) -> dict[str, Any]:
    """Options with the protocol-dependent defaults (grayscale, hopper reward) filled in."""
    resolved = resolve_options("dmc_distracted", options, OPTION_SPECS)
    is_repo = resolved["protocol"] == "repo"
    for name in ("grayscale", "hopper_dense_reward"):
        if resolved[name] is None:
            resolved[name] = is_repo
    if resolved["total_frames"] < 0:
        raise EnvOptionError("env option 'total_frames' of suite 'dmc_distracted' must be >= 0 (0: all frames).")
    return resolved


def make(task: str, settings: EnvSettings, seed: int, mode: Mode) -> DistractedDMC:
    """Build a Distracted DMC task (see the module docstring for the protocols)."""
    options = resolve_distracted_options(settings.options)
    env = DMCEnv(
        task,
        settings.image_size,
        seed,
        appearance="repo" if options["protocol"] == "repo" else "dm_control",
        hopper_dense_reward=options["hopper_dense_reward"],
        render_path=render_path_option("dmc_distracted", options),
        camera_id=options["camera_id"],
    )
    return DistractedDMC(env, background_frame_bank(settings, options, seed, mode), options["protocol"])
