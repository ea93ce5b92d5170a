"""Natural-video backgrounds: finding, decoding, caching and replaying video frames.

A video set is a directory (every video file in it, sorted) or a glob (``~`` expanded), of any
resolution and frame rate. Files are decoded with OpenCV, resized once to the frame size with
bilinear interpolation (``cv2.INTER_LINEAR``, as the authors' ``cv2.resize``) and kept as uint8 in a
per-process cache, so the train and eval environments of one run (or many envs of one process)
decode each file once. A glob that matches nothing or more than :data:`MAX_VIDEO_FILES` paths, a
recursive glob over the whole file system, or a file OpenCV cannot decode, raises
:class:`VideoSourceError` naming it. :func:`check_video_source` does these checks up front,
without decoding whole videos, so a recipe's mistakes show before any job starts.

A :class:`FrameBank` is the sequence an environment replays: clips concatenated in a shuffled
order until ``total_frames`` frames (all clips' frames when ``total_frames`` is None), a start frame
drawn once, then one frame per call to :meth:`FrameBank.next_frame`, wrapping around at the end.
Its position is its only state (``state_dict``), so a resumed run continues where it stopped.
"""

from __future__ import annotations

import functools
import glob
import itertools
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np

from .base import EnvSettings, Mode

VIDEO_SUFFIXES = frozenset({".mp4", ".avi", ".mkv", ".mov", ".webm", ".m4v", ".mpg", ".mpeg", ".gif"})
MAX_VIDEO_FILES = 10_000  # paths a directory or glob may name
DECODE_CHECKED_FILES = 8  # files whose first frame check_video_source decodes
_Item = TypeVar("_Item")


class VideoSourceError(ValueError):
    """A video set that names no file, or a file that cannot be decoded.

    ``reason`` says what is wrong; ``hint``, where there is one, what to do about it. The runner
    puts its own note on relative paths between the two.
    """

    def __init__(self, reason: str, hint: str | None = None) -> None:
        self.reason = reason.rstrip(".")
        self.hint = hint
        super().__init__(f"{self.reason}; {hint}" if hint else f"{self.reason}.")


# the one source a new user is likely to lack: the paper's recipes point at clips they download
MISSING_SOURCE_HINT = (
    "the paper's Kinetics-400 clips are not shipped: the README's *Reproducing the paper* says where "
    "to put them, and any directory of video files will do instead; on the command line, "
    "--set env.videos=DIR --set env.eval_videos=DIR"
)


def resolve_video_files(spec: str) -> list[Path]:
    """The video files a directory or glob names, sorted; an error if there are none."""
    expanded = os.path.expanduser(spec)
    if os.path.isdir(expanded):
        entries = _at_most(Path(expanded).iterdir(), spec)
        files = sorted(p for p in entries if p.suffix.lower() in VIDEO_SUFFIXES)
        if not files:
            raise VideoSourceError(
                f"video directory {spec!r} holds no video files (looked for {', '.join(sorted(VIDEO_SUFFIXES))})."
            )
        return files
    if not glob.has_magic(expanded) and not os.path.exists(expanded):
        raise VideoSourceError(f"no videos at {spec}: no such file or directory", MISSING_SOURCE_HINT)
    if "**" in expanded and os.path.dirname(expanded.split("**", 1)[0]) in ("", os.sep):
        raise VideoSourceError(f"video glob {spec!r} would search the whole file system; start it at a directory.")
    matches = _at_most(glob.iglob(expanded, recursive=True), spec)
    files = sorted(Path(match) for match in matches if os.path.isfile(match))
    if not files:
        raise VideoSourceError(f"video glob {spec!r} matches no files.")
    return files


def _at_most(paths: Iterable[_Item], spec: str) -> list[_Item]:
    """The first paths of ``paths``; an error if there are more than :data:`MAX_VIDEO_FILES`."""
    found = list(itertools.islice(paths, MAX_VIDEO_FILES + 1))
    if len(found) > MAX_VIDEO_FILES:
        raise VideoSourceError(f"video source {spec!r} names more than {MAX_VIDEO_FILES} paths; narrow it down.")
    return found


def check_video_source(spec: str) -> list[Path]:
    """The files of ``spec``, each checked readable, and the first frame of the first few decoded.

    Raises :class:`VideoSourceError` naming the source or the file.
    """
    files = resolve_video_files(spec)
    for path in files:
        if not os.access(path, os.R_OK):
            raise VideoSourceError(f"video file {str(path)!r} of {spec!r} is not readable.")
    for path in files[:DECODE_CHECKED_FILES]:
        capture = cv2.VideoCapture(str(path))
        try:
            ok, _ = capture.read()
        finally:
            capture.release()
        if not ok:
            raise VideoSourceError(f"cannot decode video file {str(path)!r} of {spec!r} (OpenCV read no frame).")
    return files


@functools.lru_cache(maxsize=None)
def decode_video(path: Path, size: int, grayscale: bool) -> np.ndarray:
    """All frames of ``path`` resized to ``size`` x ``size``: uint8 (T, size, size, 1 or 3), RGB."""
    capture = cv2.VideoCapture(str(path))
    frames: list[np.ndarray] = []
    try:
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            frames.append(_convert_frame(frame, size, grayscale))
    finally:
        capture.release()
    if not frames:
        raise VideoSourceError(f"cannot decode video file {str(path)!r} (OpenCV read no frame).")
    bank = np.stack(frames)
    bank.flags.writeable = False  # shared by every environment of the process
    return bank


def _convert_frame(frame_bgr: np.ndarray, size: int, grayscale: bool) -> np.ndarray:
    resized = cv2.resize(frame_bgr, (size, size), interpolation=cv2.INTER_LINEAR)
    if grayscale:
        return cv2.cvtColor(resized, cv2.COLOR_BGR2GRAY)[..., None]
    return cv2.cvtColor(resized, cv2.COLOR_BGR2RGB)


class FrameBank:
    """Frames replayed in order from a start position, wrapping around."""

    def __init__(self, frames: np.ndarray, start: int = 0) -> None:
        if frames.ndim != 4 or frames.dtype != np.uint8 or len(frames) == 0:
            raise ValueError(f"frames must be non-empty uint8 (N, H, W, C), got {frames.dtype} {frames.shape}")
        self.frames = frames
        self.position = start % len(frames)

    def __len__(self) -> int:
        return len(self.frames)

    def next_frame(self) -> np.ndarray:
        """The frame at the current position, then advance by one."""
        frame = self.frames[self.position]
        self.position = (self.position + 1) % len(self.frames)
        return frame

    def state_dict(self) -> dict[str, Any]:
        return {"video_position": self.position}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.position = int(state["video_position"]) % len(self.frames)


def video_frame_bank(
    spec: str, size: int, *, grayscale: bool, total_frames: int | None, rng: np.random.Generator
) -> FrameBank:
    """Clips of ``spec`` in a shuffled order, cut or cycled to ``total_frames``, random start."""
    files = resolve_video_files(spec)
    clips: list[np.ndarray] = []
    collected = 0
    # Cycle through the files, reshuffled on each pass, until enough frames are collected.
    while total_frames is None or collected < total_frames:
        for index in rng.permutation(len(files)):
            clip = decode_video(files[index], size, grayscale)
            if total_frames is not None:
                clip = clip[: total_frames - collected]
            clips.append(clip)
            collected += len(clip)
            if total_frames is not None and collected >= total_frames:
                break
        if total_frames is None:
            break
    frames = np.concatenate(clips)
    return FrameBank(frames, start=int(rng.integers(len(frames))))


def procedural_frame_bank(size: int, *, rng: np.random.Generator, num_frames: int = 500) -> FrameBank:
    """A moving colour pattern standing in for natural videos when none are configured.

    Drifting sinusoidal waves of random direction, frequency, speed and colour, summed: it changes
    every frame and covers the whole frame, but it is *not* the paper's protocol (natural videos).
    """
    num_waves = 6
    grid = np.linspace(0.0, 1.0, size, dtype=np.float32)
    xs, ys = np.meshgrid(grid, grid)
    directions = rng.uniform(0, 2 * np.pi, num_waves).astype(np.float32)
    frequencies = rng.uniform(2.0, 9.0, num_waves).astype(np.float32)
    speeds = rng.uniform(0.02, 0.12, num_waves).astype(np.float32)
    colours = rng.uniform(0.0, 1.0, (num_waves, 3)).astype(np.float32)
    phase = (np.cos(directions)[:, None, None] * xs + np.sin(directions)[:, None, None] * ys) * frequencies[:, None, None]
    frames = np.empty((num_frames, size, size, 3), dtype=np.uint8)
    for t in range(num_frames):
        waves = 0.5 + 0.5 * np.sin(2 * np.pi * (phase + speeds[:, None, None] * t))  # (waves, H, W)
        image = np.einsum("wyx,wc->yxc", waves, colours) / num_waves * 2.0
        frames[t] = np.clip(image * 255.0, 0, 255).astype(np.uint8)
    return FrameBank(frames, start=int(rng.integers(num_frames)))


def background_frame_bank(settings: EnvSettings, options: dict[str, Any], seed: int, mode: Mode) -> FrameBank:
    """The background frames of a distracted suite's env, from its resolved ``options``
    (``video_seed``, ``total_frames``, ``grayscale``): the evaluation clips for an eval env when
    ``settings.eval_videos`` is set, else the training clips, else the procedural pattern."""
    video_seed = seed if options["video_seed"] is None else options["video_seed"]
    rng = np.random.default_rng(video_seed)
    spec = settings.eval_videos if mode == "eval" and settings.eval_videos else settings.videos
    if spec is None:
        return procedural_frame_bank(settings.image_size, rng=rng)
    total_frames = options["total_frames"] or None
    return video_frame_bank(spec, settings.image_size, grayscale=options["grayscale"], total_frames=total_frames, rng=rng)


class VideoBackdrop:
    """An env whose background shows the frames of a :class:`FrameBank`, one frame per environment
    step and per reset; subclasses composite ``self._frame`` into ``self.env``'s picture in ``render``.

    The video is not rewound at reset (it advances as on every step); ``state_dict()`` carries its
    position, so a resumed run sees the same frames.
    """

    def __init__(self, env: Any, background: FrameBank) -> None:
        self.env = env
        self.background = background
        self.action_dim = env.action_dim
        self.observation_shape = env.observation_shape
        self._frame = background.frames[background.position]

    def render(self) -> np.ndarray:
        raise NotImplementedError

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        self.env.reset(seed=seed)
        self._frame = self.background.next_frame()
        return self.render(), {}

    def step(self, action: np.ndarray) -> tuple[float, bool, dict[str, Any]]:
        reward, terminated, info = self.env.step(action)
        self._frame = self.background.next_frame()
        return reward, terminated, info

    def state_dict(self) -> dict[str, Any]:
        return self.background.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.background.load_state_dict(state)

    def close(self) -> None:
        self.env.close()
