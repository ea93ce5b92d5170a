"""The reports as one call each: what ``minco table`` and ``minco plot`` do, without the CLI."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from .figures import PlotOutcome
from .final import FinalSpec
from .grid import GridTable
from .load import Results, ResultsNotFoundError, Run, load_results
from .paper import PaperNumbers, find_paper_dir, load_paper_numbers
from .plots import (
    PlotKind,
    plot_ablation_curves,
    plot_gradient_conflict,
    plot_hparam_sweeps,
    plot_learning_curves,
    plot_performance_profiles,
)
from .probe import Reconstruct, plot_probe
from .stats import DEFAULT_BOOTSTRAP_REPS
from .table import build_report


@dataclass
class TableReport:
    """The tables of a results root and what was read to make them."""

    tables: list[GridTable]
    results: Results


@dataclass
class PlotReport:
    """The figures written for a results root and what was read to make them."""

    outcome: PlotOutcome
    results: Results


def open_results(root: Path, task: str | None = None) -> Results:
    """Load a results root, keeping only ``task`` (a full id or a bare name) when given.

    Raises :class:`ResultsNotFoundError` when the root does not exist or has no readable run
    (of that task), naming how many run directories were skipped.
    """
    results = load_results(root)
    if task is not None:
        results.runs = select_task(results.runs, task)
    if not results.runs:
        skipped = f" ({len(results.skipped)} run directories skipped as unreadable)" if results.skipped else ""
        scope = f" of task {task}" if task is not None else ""
        raise ResultsNotFoundError(f"no runs{scope} under {root}{skipped}")
    return results


def select_task(runs: Sequence[Run], task: str) -> list[Run]:
    """Runs of a task given as ``suite:name`` (exact) or ``name`` (any suite)."""
    if ":" in task:
        return [run for run in runs if run.task == task]
    return [run for run in runs if run.task_name == task]


def paper_numbers_for(root: Path) -> PaperNumbers | None:
    """The paper's numbers shipped with the results root (or the source checkout), if any."""
    paper_dir = find_paper_dir(root)
    return load_paper_numbers(paper_dir) if paper_dir else None


def table_report(
    root: Path,
    spec: FinalSpec | None = None,
    include_paper: bool = True,
    bootstrap_reps: int = DEFAULT_BOOTSTRAP_REPS,
) -> TableReport:
    """Every table for a results root (see ``table.build_report``); ``spec`` defaults to ``FinalSpec()``."""
    results = open_results(root)
    paper = paper_numbers_for(root)
    tables = build_report(results.runs, spec or FinalSpec(), paper if include_paper else None, bootstrap_reps)
    return TableReport(tables, results)


def plot_report(
    root: Path,
    kind: PlotKind,
    out_dir: Path,
    spec: FinalSpec | None = None,
    task: str | None = None,
    frames: int = 8,
    bootstrap_reps: int = DEFAULT_BOOTSTRAP_REPS,
    reconstruct: Reconstruct | None = None,
) -> PlotReport:
    """Write one kind of figure for a results root (PNG + PDF; the probe also a GIF)."""
    results = open_results(root, task)
    paper = paper_numbers_for(root)
    runs = results.runs
    if kind is PlotKind.curves:
        outcome = plot_learning_curves(runs, out_dir, paper)
    elif kind is PlotKind.ablation:
        outcome = plot_ablation_curves(runs, out_dir, paper)
    elif kind is PlotKind.hparams:
        outcome = plot_hparam_sweeps(runs, out_dir, paper)
    elif kind is PlotKind.conflict:
        outcome = plot_gradient_conflict(runs, out_dir, paper)
    elif kind is PlotKind.profile:
        outcome = plot_performance_profiles(runs, out_dir, spec or FinalSpec(), paper, bootstrap_reps)
    else:
        outcome = plot_probe(runs, out_dir, frames, reconstruct)
    return PlotReport(outcome, results)
