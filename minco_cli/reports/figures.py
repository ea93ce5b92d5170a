"""Shared figure plumbing: panel layout, the paper-like style, method colours, saving PNG + PDF.

Figures are built on :class:`matplotlib.figure.Figure` directly (no pyplot), so no GUI backend is
touched and nothing stays open between figures. Sizes are fixed by the panel count and the legend
(no tight bounding box), so a figure's pixel size is known in advance: see :func:`figure_inches`.
Titles are sized to fit on one line, the legend wraps into as many rows as its labels need (and
the figure grows by them, so nothing is clipped), and PDFs embed TrueType fonts (``pdf.fonttype
42``: no Type 3 fonts, as journals ask).
"""

from __future__ import annotations

import math
import re
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # matplotlib is imported where a figure is drawn: it costs a second of `minco --help`
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

DPI = 150
PANEL_INCHES = (3.4, 2.6)
LEGEND_ROW_INCHES = 0.16  # one line of legend text, 24 px at DPI: figure sizes stay whole pixels
LEGEND_POINTS = 8
TITLE_INCHES = 0.36
TITLE_POINTS = 11
SMALLEST_TITLE_POINTS = 6
# Average glyph width in em (DejaVu Sans), used to size titles and legend columns before drawing.
_GLYPH_EM = 0.6
# Legend handle and spacing around a label, in inches.
_LEGEND_ENTRY_EXTRA_INCHES = 0.55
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


def text_inches(text: str, points: float) -> float:
    """About how wide ``text`` is at ``points`` (an estimate from the average glyph width)."""
    return len(text) * _GLYPH_EM * points / 72


def legend_layout(labels: Sequence[str], width: float) -> tuple[int, int, list[str]]:
    """(columns, text lines, labels as drawn) of a legend laid out across ``width`` inches.

    Labels that fit side by side share rows; a label too wide for the figure is wrapped onto
    several lines (one column then), so no legend entry runs past the figure's edge.
    """
    if not labels:
        return 1, 0, []
    entry = max(text_inches(label, LEGEND_POINTS) for label in labels) + _LEGEND_ENTRY_EXTRA_INCHES
    if entry <= width:
        columns = max(1, min(len(labels), int(width // entry)))
        return columns, math.ceil(len(labels) / columns), list(labels)
    characters = max(8, int((width - _LEGEND_ENTRY_EXTRA_INCHES) / text_inches("x", LEGEND_POINTS)))
    wrapped = [textwrap.fill(label, characters, break_on_hyphens=False) for label in labels]
    return 1, sum(label.count("\n") + 1 for label in wrapped), wrapped


def figure_inches(panels: int, legend_labels: Sequence[str] = ()) -> tuple[float, float]:
    """Width and height of a panel figure with a title and, below, as many legend rows as needed."""
    rows, columns = panel_grid(panels)
    width = columns * PANEL_INCHES[0]
    _, legend_lines, _ = legend_layout(legend_labels, width)
    return width, rows * PANEL_INCHES[1] + legend_lines * LEGEND_ROW_INCHES + TITLE_INCHES


def fit_line(text: str, width: float, points: float) -> tuple[str, float]:
    """``text`` and a font size (at most ``points``) at which it fits on one line of ``width`` inches.

    The size shrinks down to :data:`SMALLEST_TITLE_POINTS`; text still too wide is shortened with "…".
    """
    fitting = points * width / max(text_inches(text, points), 1e-9)
    size = max(SMALLEST_TITLE_POINTS, min(points, math.floor(fitting * 2) / 2))
    if text_inches(text, size) <= width:
        return text, size
    keep = max(1, int(width / text_inches("x", size)) - 1)
    return text[:keep] + "…", size


def set_panel_title(axis: Axes, text: str, points: float = 9) -> None:
    """A panel's title on one line of its panel."""
    title, size = fit_line(text, PANEL_INCHES[0] * 0.9, points)
    axis.set_title(title, fontsize=size)


def panel_figure(panels: int, title: str, legend_labels: Sequence[str]) -> tuple[Figure, list[Axes]]:
    """A styled figure with ``panels`` axes (spare grid cells hidden), room for ``legend_labels`` below."""
    from matplotlib.figure import Figure

    rows, columns = panel_grid(panels)
    width, height = figure_inches(panels, legend_labels)
    figure = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    text, size = fit_line(title, width * 0.95, TITLE_POINTS)
    figure.suptitle(text, fontsize=size)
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
    from matplotlib.ticker import FuncFormatter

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
    """One legend for all panels, under them, in as many rows (and wrapped lines) as its labels need."""
    handles, labels = [], []
    for axis in axes:
        for handle, label in zip(*axis.get_legend_handles_labels(), strict=True):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    if handles:
        columns, _, drawn = legend_layout(labels, figure.get_figwidth())
        figure.legend(handles, drawn, loc="outside lower center", ncol=columns, fontsize=LEGEND_POINTS, frameon=False)


def save_figure(figure: Figure, out_dir: Path, stem: str) -> list[Path]:
    """Write ``<stem>.png`` and ``<stem>.pdf`` (TrueType fonts) under ``out_dir``; return both paths."""
    import matplotlib

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{stem}.png", out_dir / f"{stem}.pdf"]
    # TrueType (Type 42) fonts in PDFs, never Type 3 bitmaps.
    with matplotlib.rc_context({"pdf.fonttype": 42, "ps.fonttype": 42}):
        for path in paths:
            figure.savefig(path, dpi=DPI)
    return paths


def file_stem(*parts: str) -> str:
    """A file name from task ids and group labels: anything but letters, digits, ``.-_`` becomes ``_``."""
    return "_".join(re.sub(r"[^A-Za-z0-9._-]+", "_", part).strip("_") for part in parts)
