"""Probe reconstructions (Fig. 7-8): original frames next to the probe decoder's output.

The probe decoder reconstructs observations from detached latent states, so what it draws
is what the representation kept: with MInCo the agent, not the background video. The trainer
provides the reconstructions (``minco_cli.trainer.probe.probe_reconstructions``); this module
only draws them, as a two-row strip figure (PNG + PDF) and as an animated GIF.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from PIL import Image

from .figures import DPI, PlotOutcome, file_stem, fit_line, save_figure
from .grouping import GroupKey, RunGroup
from .load import Run

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# (run directory, number of frames) -> (originals, reconstructions), each uint8 (N, 3, H, W).
Reconstruct = Callable[[Path, int], tuple[np.ndarray, np.ndarray]]
FRAME_INCHES = 0.9
LABEL_INCHES = 1.0
GIF_SCALE = 2
GIF_FRAME_MS = 120


class ProbeUnavailableError(Exception):
    """The trainer's probe reconstruction function cannot be imported."""


@dataclass(frozen=True)
class ProbeChoice:
    """Which run of each group to reconstruct (``seed``; None: the lowest with a checkpoint) and how many frames."""

    seed: int | None = None
    frames: int = 8


def check_probe_frames(originals: np.ndarray, reconstructions: np.ndarray) -> None:
    """Raise ValueError unless both are uint8 arrays of the same shape (N, 3, H, W), N >= 1."""
    for name, frames in (("originals", originals), ("reconstructions", reconstructions)):
        if not isinstance(frames, np.ndarray) or frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[1] != 3:
            raise ValueError(f"{name} must be a uint8 array of shape (N, 3, H, W), got {_describe(frames)}")
    if originals.shape != reconstructions.shape or originals.shape[0] == 0:
        raise ValueError(f"originals {originals.shape} and reconstructions {reconstructions.shape} must match, N >= 1")


def probe_figure_inches(frames: int) -> tuple[float, float]:
    """Width and height of the strip figure for a number of frames."""
    return LABEL_INCHES + frames * FRAME_INCHES, 2 * FRAME_INCHES + 0.4


def draw_probe_strip(originals: np.ndarray, reconstructions: np.ndarray, title: str) -> Figure:
    """Top row the original frames, bottom row the reconstructions, one column per time step."""
    check_probe_frames(originals, reconstructions)
    from matplotlib.figure import Figure

    frames = originals.shape[0]
    figure = Figure(figsize=probe_figure_inches(frames), dpi=DPI)
    text, size = fit_line(title, probe_figure_inches(frames)[0] * 0.95, 9)
    figure.suptitle(text, fontsize=size)
    grid = figure.subplots(2, frames, squeeze=False, gridspec_kw={"wspace": 0.04, "hspace": 0.04})
    figure.subplots_adjust(left=LABEL_INCHES / probe_figure_inches(frames)[0], right=0.99, top=0.82, bottom=0.02)
    for row, (label, images) in enumerate((("original", originals), ("reconstruction", reconstructions))):
        for column in range(frames):
            axis = grid[row][column]
            axis.imshow(images[column].transpose(1, 2, 0), interpolation="nearest")
            axis.set_xticks([])
            axis.set_yticks([])
        grid[row][0].set_ylabel(label, fontsize=8, rotation=0, ha="right", va="center")
    return figure


def write_probe_gif(originals: np.ndarray, reconstructions: np.ndarray, path: Path) -> Path:
    """An animated GIF, each frame the original and its reconstruction side by side."""
    check_probe_frames(originals, reconstructions)
    pairs = np.concatenate([originals, reconstructions], axis=3).transpose(0, 2, 3, 1)
    scaled = pairs.repeat(GIF_SCALE, axis=1).repeat(GIF_SCALE, axis=2)
    images = [Image.fromarray(frame) for frame in scaled]
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=GIF_FRAME_MS, loop=0)
    return path


def plot_probe(
    groups: dict[GroupKey, RunGroup], out_dir: Path, choice: ProbeChoice, reconstruct: Reconstruct | None = None
) -> PlotOutcome:
    """Strip and GIF for one run per group: the chosen seed (default: the lowest) with a checkpoint.

    The trainer keeps only a run's latest checkpoint, so the figure says which env step the run
    had reached. ``reconstruct`` defaults to the trainer's ``probe_reconstructions`` (imported
    here, only when needed); a run whose reconstruction fails is noted and the others still drawn.
    """
    chosen = probe_runs(groups, choice.seed)
    if not chosen:
        wanted = f" of seed {choice.seed}" if choice.seed is not None else ""
        return PlotOutcome(notes=[f"no run{wanted} has a checkpoint/ to reconstruct from"])
    reconstruct = reconstruct or _trainer_probe()
    outcome = PlotOutcome()
    for group, run in chosen:
        try:
            originals, reconstructions = reconstruct(run.path, choice.frames)
            check_probe_frames(originals, reconstructions)
        except Exception as error:  # a broken checkpoint must not stop the other runs' figures
            outcome.notes.append(f"{run.path}: probe reconstruction failed: {error}")
            continue
        stem = file_stem("probe", group.label, run.task, f"seed{run.seed}")
        title = f"{group.label}, {run.task}, seed {run.seed}, latest checkpoint: run at env step {run.last_env_step:,}"
        outcome.paths += save_figure(draw_probe_strip(originals, reconstructions, title), out_dir, stem)
        outcome.paths.append(write_probe_gif(originals, reconstructions, out_dir / f"{stem}.gif"))
    return outcome


def probe_runs(groups: dict[GroupKey, RunGroup], seed: int | None = None) -> list[tuple[RunGroup, Run]]:
    """One run per group that has a checkpoint: of ``seed`` when given, else the lowest seed."""
    chosen = []
    for group in groups.values():
        candidates = [
            run for run in group.runs if (run.path / "checkpoint").is_dir() and (seed is None or run.seed == seed)
        ]
        if candidates:
            chosen.append((group, min(candidates, key=lambda run: run.seed)))
    return chosen


def _trainer_probe() -> Reconstruct:
    try:
        from minco_cli.trainer.probe import probe_reconstructions
    except ImportError as error:
        raise ProbeUnavailableError(
            "probe reconstructions need minco_cli.trainer.probe.probe_reconstructions, "
            f"which cannot be imported: {error}"
        ) from error
    return probe_reconstructions


def _describe(frames: object) -> str:
    if isinstance(frames, np.ndarray):
        return f"{frames.dtype} {frames.shape}"
    return type(frames).__name__
