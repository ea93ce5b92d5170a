"""``minco table`` and ``minco plot``: paper-style tables and figures from a results root.

Thin wrappers over :mod:`minco_cli.reports`. Exit codes: 0 done (runs that could not be used are
listed as warnings on stderr), 1 nothing could be drawn (the reason is printed), 2 bad input: the
results directory does not exist or holds no run, or a filter matches nothing.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, NoReturn, TypeVar

import typer
from rich.console import Console
from rich.markup import escape

from minco_cli.commands.messages import print_error
from minco_cli.commands.results_root import ResultsArgument, ResultsOption, results_root
from minco_cli.reports import (
    BadSelectionError,
    Band,
    CurveStyle,
    FinalSpec,
    NothingToReportError,
    PlotKind,
    ProbeUnavailableError,
    Results,
    ResultsNotFoundError,
    Selection,
    TableFormat,
    open_results,
    parse_where,
    plot_report,
    render_runs_csv,
    render_text,
    table_report,
    to_rich,
)
from minco_cli.reports.grouping import group_runs
from minco_cli.reports.stats import DEFAULT_BOOTSTRAP_REPS

# Wide enough to measure any table at its natural width.
UNBOUNDED_WIDTH = 10_000
# Beyond this many skipped runs the warning lists only a count (a queue may hold thousands).
MAX_LISTED_SKIPS = 20

Report = TypeVar("Report")

AtOption = Annotated[
    int | None,
    typer.Option("--at", min=0, help="final = the eval at or nearest before this env step (k = 1 unless --last)"),
]
LastOption = Annotated[
    int | None,
    typer.Option("--last", min=1, help="final = mean of the last K evals (default 3; 1 with --at)"),
]
RepsOption = Annotated[int, typer.Option("--bootstrap-reps", min=100, help="bootstrap resamples for 95% CIs")]
RecipeOption = Annotated[
    str | None, typer.Option("--recipe", help="only the jobs of this recipe (queue membership, else its expansion)")
]
WhereOption = Annotated[
    list[str] | None, typer.Option("--where", help="only runs whose config has KEY=VALUE (dotted key; repeatable)")
]
GroupByOption = Annotated[
    list[str] | None, typer.Option("--group-by", help="a column / line per value of this config key (repeatable)")
]
MethodOption = Annotated[list[str] | None, typer.Option("--method", help="only this method (repeatable)")]
TaskOption = Annotated[list[str] | None, typer.Option("--task", help="only this task, suite:name or name (repeatable)")]


def table_command(
    results_argument: ResultsArgument = None,
    results_option: ResultsOption = None,
    table_format: Annotated[TableFormat, typer.Option("--format", "-f", help="output format")] = TableFormat.terminal,
    at: AtOption = None,
    last: LastOption = None,
    paper: Annotated[
        bool, typer.Option("--paper/--no-paper", help="add the paper's columns (Table I, Table II)")
    ] = True,
    bootstrap_reps: RepsOption = DEFAULT_BOOTSTRAP_REPS,
    recipe: RecipeOption = None,
    where: WhereOption = None,
    group_by: GroupByOption = None,
    method: MethodOption = None,
    task: TaskOption = None,
    long: Annotated[
        bool, typer.Option("--long", help="with --format csv: one row per run and evaluation, with config keys")
    ] = False,
) -> None:
    """Table I (tasks x methods, mean ± std over seeds), ablations, Table II and aggregate statistics."""
    results = results_root(results_argument, results_option)
    errors = Console(stderr=True, soft_wrap=True)
    if long and table_format is not TableFormat.csv:
        _fail("--long needs --format csv", 2)
    if long:
        # The long table needs the runs and their groups only: no statistics are computed.
        selected = _report_or_exit(
            errors, lambda selection: open_results(results, selection, group_by or ()), recipe, where, method, task
        )
        sys.stdout.write(render_runs_csv(group_runs(selected.runs, group_by or ()).values(), results))
        print_load_warnings(selected, errors)
        return
    report = _report_or_exit(
        errors,
        lambda selection: table_report(
            results, FinalSpec(at_step=at, last_k=last), paper, bootstrap_reps, selection, group_by or ()
        ),
        recipe,
        where,
        method,
        task,
    )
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
    results_argument: ResultsArgument = None,
    results_option: ResultsOption = None,
    kind: Annotated[PlotKind, typer.Option("--kind", "-k", help="which figure")] = PlotKind.curves,
    out: Annotated[Path, typer.Option("--out", help="directory for the PNG/PDF (and GIF) files")] = Path("out/figures"),
    task: TaskOption = None,
    method: MethodOption = None,
    recipe: RecipeOption = None,
    where: WhereOption = None,
    group_by: GroupByOption = None,
    at: AtOption = None,
    last: LastOption = None,
    band: Annotated[Band, typer.Option("--band", help="curves: ± one std, or the 95% bootstrap CI")] = Band.std,
    smooth: Annotated[int, typer.Option("--smooth", min=1, help="curves: moving average over K evals")] = 1,
    frames: Annotated[int, typer.Option("--frames", min=1, help="frames in the probe strip and GIF")] = 8,
    seed: Annotated[int | None, typer.Option("--seed", min=0, help="probe: this seed (default: the lowest)")] = None,
    bootstrap_reps: RepsOption = DEFAULT_BOOTSTRAP_REPS,
) -> None:
    """Figures in the paper's style: curves, ablation, hparams (a/b/c sweeps), conflict, probe, profile."""
    results = results_root(results_argument, results_option)
    errors = Console(stderr=True, soft_wrap=True)
    style = CurveStyle(band, smooth, bootstrap_reps)
    spec = FinalSpec(at_step=at, last_k=last)
    try:
        report = _report_or_exit(
            errors,
            lambda selection: plot_report(results, kind, out, spec, selection, group_by or (), style, frames, seed),
            recipe,
            where,
            method,
            task,
        )
    except ProbeUnavailableError as error:
        _fail(str(error), 1)
    console = Console()
    for path in report.outcome.paths:
        console.print(f"wrote {escape(str(path))}")
    for note in report.outcome.notes:
        errors.print(f"[yellow]note:[/yellow] {escape(note)}")
    print_load_warnings(report.results, errors)
    if not report.outcome.paths:
        _fail(f"nothing to draw for --kind {kind.value}", 1)


def _report_or_exit(
    errors: Console,
    make: Callable[[Selection], Report],
    recipe: str | None,
    where: list[str] | None,
    methods: list[str] | None,
    tasks: list[str] | None,
) -> Report:
    """Build the selection and the report; bad input exits 2, nothing to report exits 1."""
    try:
        selection = Selection(recipe, parse_where(where or ()), tuple(methods or ()), tuple(tasks or ()))
        return make(selection)
    except (ResultsNotFoundError, BadSelectionError) as error:
        _fail(str(error), 2)
    except NothingToReportError as error:
        print_load_warnings(error.results, errors)
        _fail(str(error), 1)


def _fail(message: str, code: int) -> NoReturn:
    print_error(message)
    raise typer.Exit(code)


def print_load_warnings(results: Results, errors: Console) -> None:
    """Skipped runs (each with its reason, up to a limit) and notes about runs that were read."""
    for skipped in results.skipped[:MAX_LISTED_SKIPS]:
        errors.print(f"[yellow]warning:[/yellow] skipped {escape(str(skipped.path))}: {escape(skipped.reason)}")
    if len(results.skipped) > MAX_LISTED_SKIPS:
        errors.print(f"[yellow]warning:[/yellow] ... and {len(results.skipped) - MAX_LISTED_SKIPS} more skipped runs")
    for warning in results.warnings:
        errors.print(f"[yellow]warning:[/yellow] {escape(warning)}")
