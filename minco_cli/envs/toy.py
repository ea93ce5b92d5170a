"""``toy:reach``: a tiny pixel task that renders in microseconds, for tests and learning checks.

A point moves in the unit square (its velocity is the action) and must reach the target at the
centre. Each episode starts the point at least ``_START_DISTANCE`` from the target; the reward is
dense and smooth everywhere, rising linearly from 0 at ``_REWARD_RADIUS`` (beyond the square's
corners) to 1 on the target, so a world model learns it from few samples. Both are drawn as discs on a
dark background. A random policy scores little; a policy that steers to the target and stays there
scores near ``time_limit / action_repeat``. It is not a benchmark of the paper.

``toy:reach-distracted`` is the same task in front of natural video: the dark background is
replaced by the frames of ``env.videos`` (``env.eval_videos`` for evaluation when set), which
advance one frame per environment step and per reset, as in Distracted DMC's ``repo`` protocol
(grayscale, 1,000 frames preloaded, random start); without videos it is the procedural moving
pattern. It is learned within minutes on a CPU while the background changes every frame, so a
quickstart can show a method coping with a distracting background. Its options:
``total_frames`` (default 1000; 0 = every frame), ``grayscale`` (default true), ``video_seed``
(default: the env seed); ``state_dict()`` carries the video position. ``toy:reach`` takes any options
(unchecked: the runner's stand-in jobs keep theirs there).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import EnvSettings, Mode
from .options import EnvOptionError, OptionSpec, resolve_options
from .videos import VideoBackdrop, background_frame_bank

TASKS = ("reach", "reach-distracted")

# the options of reach-distracted; toy:reach takes any (the runner's stand-in jobs keep theirs there)
DISTRACTED_OPTION_SPECS: dict[str, OptionSpec] = {
    "total_frames": OptionSpec(int, 1000, None, "frames preloaded (0: all)"),
    "grayscale": OptionSpec(bool, True, None, "grayscale video frames"),
    "video_seed": OptionSpec(int, None, None, "seed of the video order and start frame"),
}


def option_specs(task: str) -> dict[str, OptionSpec] | None:
    """The options a toy task accepts: reach-distracted's; None (any) for reach."""
    return DISTRACTED_OPTION_SPECS if task == "reach-distracted" else None

_SPEED = 0.08
_REWARD_RADIUS = 0.75
_START_DISTANCE = 0.35
_TARGET = np.array([0.5, 0.5])
BACKGROUND_LEVEL = 20


class ToyReach:
    """Single control step of the toy task (no action repeat)."""

    action_dim = 2

    def __init__(self, image_size: int, seed: int) -> None:
        self.observation_shape = (3, image_size, image_size)
        self._size = image_size
        self._rng = np.random.default_rng(seed)
        self._position = np.zeros(2)
        grid = (np.arange(image_size) + 0.5) / image_size
        self._xs, self._ys = np.meshgrid(grid, grid)

    @property
    def position(self) -> np.ndarray:
        """The point's (x, y) in [0, 1] (for probes that compare a latent with the true state)."""
        return self._position.copy()

    @property
    def target(self) -> np.ndarray:
        """The target's (x, y), fixed."""
        return _TARGET.copy()

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._position = self._rng.uniform(0.05, 0.95, size=2)
        while np.linalg.norm(self._position - _TARGET) < _START_DISTANCE:
            self._position = self._rng.uniform(0.05, 0.95, size=2)
        return self.render(), {}

    def step(self, action: np.ndarray) -> tuple[float, bool, dict[str, Any]]:
        self._position = np.clip(self._position + _SPEED * np.asarray(action, dtype=float), 0.0, 1.0)
        distance = float(np.linalg.norm(self._position - _TARGET))
        reward = max(0.0, 1.0 - distance / _REWARD_RADIUS)
        return reward, False, {"distance": distance}

    def render(self, background: np.ndarray | None = None) -> np.ndarray:
        """The frame (3, H, W) uint8: the discs over a dark fill, or over ``background``
        ((H, W, 1) grayscale or (H, W, 3) colour uint8, e.g. a video frame)."""
        if background is None:
            frame = np.full((3, self._size, self._size), BACKGROUND_LEVEL, dtype=np.uint8)
        else:
            frame = np.ascontiguousarray(np.broadcast_to(background, (self._size, self._size, 3)).transpose(2, 0, 1))
        # a large agent disc: small objects take a pixel world model many updates to notice
        for centre, colour, radius in ((_TARGET, (40, 220, 40), 0.06), (self._position, (230, 60, 60), 0.15)):
            inside = (self._xs - centre[0]) ** 2 + (self._ys - centre[1]) ** 2 < radius**2
            for channel, value in enumerate(colour):
                frame[channel][inside] = value
        return frame

    def close(self) -> None:
        pass


class DistractedToyReach(VideoBackdrop):
    """A :class:`ToyReach` drawn over the frames of a :class:`FrameBank`."""

    env: ToyReach

    def render(self) -> np.ndarray:
        return self.env.render(self._frame)

    def render_undistracted(self) -> np.ndarray:
        """The same state on the plain dark background, uint8 (3, H, W)."""
        return self.env.render()


def make(task: str, settings: EnvSettings, seed: int, mode: Mode) -> ToyReach | DistractedToyReach:
    """Build a toy task; ``mode`` picks the clips of ``reach-distracted`` (train and eval are otherwise the same)."""
    reach = ToyReach(settings.image_size, seed)
    if task == "reach":
        return reach
    options = resolve_options("toy", settings.options, DISTRACTED_OPTION_SPECS)
    if options["total_frames"] < 0:
        raise EnvOptionError("env option 'total_frames' of suite 'toy' must be >= 0 (0: all frames).")
    return DistractedToyReach(reach, background_frame_bank(settings, options, seed, mode))
