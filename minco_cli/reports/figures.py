"""Shared figure plumbing: panel layout, the paper-like style, method colours, saving PNG + PDF.

Figures are built on :class:`matplotlib.figure.Figure` directly (no pyplot), so no GUI backend is
touched and nothing stays open between figures. Sizes are fixed by the panel count (no tight
bounding box), so a figure's pixel size is known in advance: see :func:`figure_inches`.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

DPI = 150
PANEL_INCHES = (3.4, 2.6)
LEGEND_INCHES = 0.55
TITLE_INCHES = 0.35
TITLE_POINTS = 11
# About how many title characters fit in an inch at TITLE_POINTS (average glyph ~0.55 em).
_TITLE_CHARACTERS_PER_INCH = 72 / (0.55 * TITLE_POINTS)
MAX_COLUMNS = 3
# The paper's three methods keep one colour in every figure; MInCo in red as the highlight.
_FIXED_COLOURS = {"minco": "#d62728", "dreamer": "#1f77b4", "repo": "#2ca02c"}
_OTHER_COLOURS = ("#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#393b79")


@dataclass
class PlotOutcome:
    """What a plot command wrote, and what it could not draw (and why)."""

    paths: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def extend(self, other: PlotOutcome) -> None:
        """Add another outcome's files and notes to this one."""
        self.paths += other.paths
        self.notes += other.notes


def panel_grid(panels: int) -> tuple[int, int]:
    """(rows, columns) for a number of panels, at most :data:`MAX_COLUMNS` wide."""
    columns = min(max(panels, 1), MAX_COLUMNS)
    return math.ceil(max(panels, 1) / columns), columns


def figure_inches(panels: int) -> tuple[float, float]:
    """Width and height of a panel figure with a title and a legend row below."""
    rows, columns = panel_grid(panels)
    return columns * PANEL_INCHES[0], rows * PANEL_INCHES[1] + LEGEND_INCHES + TITLE_INCHES


def panel_figure(panels: int, title: str) -> tuple[Figure, list[Axes]]:
    """A styled figure with ``panels`` axes (spare grid cells hidden)."""
    rows, columns = panel_grid(panels)
    width, height = figure_inches(panels)
    figure = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    figure.suptitle(textwrap.fill(title, int(width * _TITLE_CHARACTERS_PER_INCH)), fontsize=TITLE_POINTS)
    grid = figure.subplots(rows, columns, squeeze=False)
    axes = [axis for row in grid for axis in row]
    for spare in axes[panels:]:
        spare.set_visible(False)
    for axis in axes[:panels]:
        style_axes(axis)
    return figure, axes[:panels]


def style_axes(axis: Axes) -> None:
    """Light grid, no top/right spines, small ticks: close to the paper's curve panels."""
    axis.grid(True, alpha=0.3, linewidth=0.6)
    axis.spines["top"].set_visible(False)
    axis.spines["right"].set_visible(False)
    axis.tick_params(labelsize=8)


def steps_axis(axis: Axes) -> None:
    """Environment steps on x, written 250k / 1M."""
    axis.xaxis.set_major_formatter(FuncFormatter(lambda value, _: format_steps(value)))
    axis.set_xlabel("environment steps", fontsize=9)


def format_steps(value: float) -> str:
    """1500000 -> 1.5M, 250000 -> 250k, 800 -> 800."""
    if abs(value) >= 1e6:
        return f"{value / 1e6:g}M"
    if abs(value) >= 1e3:
        return f"{value / 1e3:g}k"
    return f"{value:g}"


def method_colours(labels: Sequence[str]) -> dict[str, str]:
    """A colour per label: fixed for the paper's methods, then a palette in order."""
    others = iter(_OTHER_COLOURS * (len(labels) // len(_OTHER_COLOURS) + 1))
    return {label: _FIXED_COLOURS.get(label) or next(others) for label in labels}


def add_legend(figure: Figure, axes: Sequence[Axes]) -> None:
    """One legend for all panels, in a row under them."""
    handles, labels = [], []
    for axis in axes:
        for handle, label in zip(*axis.get_legend_handles_labels(), strict=True):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    if handles:
        figure.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 6), fontsize=8, frameon=False)


def save_figure(figure: Figure, out_dir: Path, stem: str) -> list[Path]:
    """Write ``<stem>.png`` and ``<stem>.pdf`` under ``out_dir``; return both paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{stem}.png", out_dir / f"{stem}.pdf"]
    for path in paths:
        figure.savefig(path, dpi=DPI)
    return paths


def file_stem(*parts: str) -> str:
    """A file name from task ids and method names (``:`` and ``/`` replaced)."""
    return "_".join(part.replace(":", "_").replace("/", "_") for part in parts)
