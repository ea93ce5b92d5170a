"""``minco table`` and ``minco plot``: paper-style tables and figures from a results root.

Thin wrappers over :mod:`minco_cli.reports`. Exit codes: 0 done (runs that could not be read
are listed as warnings on stderr), 1 nothing could be drawn (the reason is printed), 2 the
results directory does not exist or holds no readable run.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from minco_cli.reports import (
    FinalSpec,
    PlotKind,
    ProbeUnavailableError,
    Results,
    ResultsNotFoundError,
    TableFormat,
    plot_report,
    render_text,
    table_report,
    to_rich,
)
from minco_cli.reports.stats import DEFAULT_BOOTSTRAP_REPS

# Wide enough to measure any table at its natural width.
UNBOUNDED_WIDTH = 10_000
# Beyond this many skipped runs the warning lists only a count (a queue may hold thousands).
MAX_LISTED_SKIPS = 20

ResultsArgument = Annotated[Path, typer.Argument(help="results root written by `minco run` (default: results)")]
AtOption = Annotated[
    int | None,
    typer.Option("--at", min=0, help="final = the eval at or nearest before this env step (k = 1 unless --last)"),
]
LastOption = Annotated[
    int | None,
    typer.Option("--last", min=1, help="final = mean of the last K evals (default 3; 1 with --at)"),
]
RepsOption = Annotated[int, typer.Option("--bootstrap-reps", min=100, help="bootstrap resamples for 95% CIs")]


def table_command(
    results: ResultsArgument = Path("results"),
    table_format: Annotated[TableFormat, typer.Option("--format", "-f", help="output format")] = TableFormat.terminal,
    at: AtOption = None,
    last: LastOption = None,
    paper: Annotated[bool, typer.Option("--paper/--no-paper", help="add the paper's Table I columns")] = True,
    bootstrap_reps: RepsOption = DEFAULT_BOOTSTRAP_REPS,
) -> None:
    """Table I (tasks x methods, mean ± std over seeds), ablations, Table II and aggregate IQM/mean."""
    errors = Console(stderr=True, soft_wrap=True)
    try:
        report = table_report(results, FinalSpec(at_step=at, last_k=last), paper, bootstrap_reps)
    except ResultsNotFoundError as error:
        errors.print(f"[red]error:[/red] {escape(str(error))}")
        raise typer.Exit(2) from error
    if table_format is TableFormat.terminal:
        console = Console()
        for table in report.tables:
            rich_table = to_rich(table)
            # A table wider than the terminal is printed at its natural width, never cut to "…".
            natural = console.measure(rich_table, options=console.options.update_width(UNBOUNDED_WIDTH)).maximum
            target = console if natural <= console.width else Console(width=natural)
            target.print(rich_table)
            target.print()
    else:
        sys.stdout.write(render_text(report.tables, table_format))
        if table_format is TableFormat.csv:
            # CSV stays machine-readable on stdout; its legend goes to stderr.
            for table in report.tables:
                for note in table.notes:
                    errors.print(f"{table.name}: {escape(note)}")
    print_load_warnings(report.results, errors)


def plot_command(
    results: ResultsArgument = Path("results"),
    kind: Annotated[PlotKind, typer.Option("--kind", "-k", help="which figure")] = PlotKind.curves,
    out: Annotated[Path, typer.Option("--out", help="directory for the PNG/PDF (and GIF) files")] = Path("out/figures"),
    task: Annotated[str | None, typer.Option("--task", help="only this task (suite:name or name)")] = None,
    at: AtOption = None,
    last: LastOption = None,
    frames: Annotated[int, typer.Option("--frames", min=1, help="frames in the probe strip and GIF")] = 8,
    bootstrap_reps: RepsOption = DEFAULT_BOOTSTRAP_REPS,
) -> None:
    """Figures in the paper's style: curves, ablation, hparams (a/b/c sweeps), conflict, probe, profile."""
    errors = Console(stderr=True, soft_wrap=True)
    try:
        report = plot_report(results, kind, out, FinalSpec(at_step=at, last_k=last), task, frames, bootstrap_reps)
    except ResultsNotFoundError as error:
        errors.print(f"[red]error:[/red] {escape(str(error))}")
        raise typer.Exit(2) from error
    except ProbeUnavailableError as error:
        errors.print(f"[red]error:[/red] {escape(str(error))}")
        raise typer.Exit(1) from error
    console = Console()
    for path in report.outcome.paths:
        console.print(f"wrote {escape(str(path))}")
    for note in report.outcome.notes:
        errors.print(f"[yellow]note:[/yellow] {escape(note)}")
    print_load_warnings(report.results, errors)
    if not report.outcome.paths:
        errors.print(f"[red]error:[/red] nothing to draw for --kind {kind.value}")
        raise typer.Exit(1)


def print_load_warnings(results: Results, errors: Console) -> None:
    """Skipped runs (each with its reason, up to a limit) and notes about runs that were read."""
    for skipped in results.skipped[:MAX_LISTED_SKIPS]:
        errors.print(f"[yellow]warning:[/yellow] skipped {escape(str(skipped.path))}: {escape(skipped.reason)}")
    if len(results.skipped) > MAX_LISTED_SKIPS:
        errors.print(f"[yellow]warning:[/yellow] ... and {len(results.skipped) - MAX_LISTED_SKIPS} more skipped runs")
    for warning in results.warnings:
        errors.print(f"[yellow]warning:[/yellow] {escape(warning)}")
