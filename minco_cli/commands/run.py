"""``minco run``, ``minco ablate``, ``minco status``, ``minco clean`` and ``minco bench runner``.

Thin layers over :mod:`minco_cli.runner.api`: parse options, print tables, map outcomes to exit
codes (0 all done, 1 some job failed, 2 bad input, 130 stopped by Ctrl-C).
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import typer
from rich import box
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from minco_cli.commands.messages import print_error
from minco_cli.commands.results_root import ResultsArgument, results_root
from minco_cli.commands.results_root import ResultsOption as ResultsRootOption
from minco_cli.runner.ablate import DEFAULT_ABLATION_RECIPE, ablation
from minco_cli.runner.api import ExitCode, RunOptions, RunResult, known_states, plan, run_grid
from minco_cli.runner.bench import BUSY_GOAL, OVERHEAD_GOAL_S, bench_runner
from minco_cli.runner.clean import clean_runs, format_bytes
from minco_cli.runner.display import eval_text, format_duration, format_value, grid_summary, progress_text, swept_text
from minco_cli.runner.estimate import estimate_line
from minco_cli.runner.execute import DEFAULT_JOB_FN
from minco_cli.runner.expand import Job
from minco_cli.runner.overrides import CommandLineError, parse_selection, short_task_name, split_values
from minco_cli.runner.paths import ResultsRootError, UnsafePathError, find_recipe
from minco_cli.runner.queue import JobRow
from minco_cli.runner.recipe import MAX_WORKERS, RecipeError, load_recipe
from minco_cli.runner.status import JobStatus, job_statuses
from minco_cli.runner.tracking import package_installed

console = Console()

ResultsOption = Annotated[Path, typer.Option("--results", help="results root (holds queue.sqlite and every run)")]
DryRunOption = Annotated[bool, typer.Option("--dry-run", help="print the job table and count; run nothing")]
ForceOption = Annotated[bool, typer.Option("--force", help="train again jobs that are already done")]
WorkersOption = Annotated[int | None, typer.Option(
    help=f"jobs at once, 1 to {MAX_WORKERS} (default: the recipe's resources.workers)")]
BackendOption = Annotated[str, typer.Option(help="local (subprocesses), ray, or slurm (job arrays through submitit)")]
AddressOption = Annotated[str | None, typer.Option(help="Ray cluster address (default: start a local Ray)")]
PartitionOption = Annotated[str | None, typer.Option(help="slurm: partition (default: resources.partition)")]
TimeOption = Annotated[int | None, typer.Option(
    min=1, help="slurm: time limit per job in minutes (default: resources.time_min)")]
CpusOption = Annotated[int | None, typer.Option(
    min=1, help="slurm: CPUs per job (default: resources.threads_per_worker, else 1)")]
GpusPerJobOption = Annotated[float | None, typer.Option(
    min=0.01, help="GPUs per job: 0.25 packs four jobs on a GPU (local, ray); whole GPUs on slurm")]
LimitOption = Annotated[int, typer.Option(min=0, help="dry run: rows shown (0: all)")]
LogEveryOption = Annotated[float, typer.Option(
    min=0.0, help="without a terminal: seconds between progress lines of the running jobs")]
JobOption = Annotated[str, typer.Option(hidden=True, help="job callable module:function (tests, benchmarks)")]
SetOption = Annotated[list[str], typer.Option(
    "--set", help="KEY=VALUE for every job, above every recipe setting (repeatable; any key of `minco config`)")]
TasksOption = Annotated[list[str], typer.Option(
    help="only these tasks (repeat or comma-separate; short names such as walker-walk work)")]
SeedsOption = Annotated[list[str], typer.Option(help="only these seeds (repeat or comma-separate; ranges such as 0-4; may be new ones)")]

_BAD_INPUT = (RecipeError, CommandLineError, FileNotFoundError, UnsafePathError, ResultsRootError)


def _fail(error: Exception) -> typer.Exit:
    print_error(str(error))
    return typer.Exit(ExitCode.BAD_INPUT)


def _check_workers(workers: int | None) -> None:
    """``--workers`` within the bounds of the recipe's ``resources.workers``; CommandLineError otherwise."""
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise CommandLineError(
            f"--workers {workers}: must be from 1 to {MAX_WORKERS} (the bound of resources.workers)")


@dataclass(frozen=True)
class BackendChoice:
    """The backend options shared by ``run`` and ``ablate``."""

    backend: str = "local"
    address: str | None = None
    partition: str | None = None
    time_min: int | None = None
    cpus_per_job: int | None = None
    gpus_per_job: float | None = None


_BACKENDS: dict[str, Literal["local", "ray", "slurm"]] = {"local": "local", "ray": "ray", "slurm": "slurm"}


def _options(results: Path, workers: int | None, choice: BackendChoice, force: bool, job: str,
             log_every: float) -> RunOptions:
    backend = _BACKENDS.get(choice.backend)
    if backend is None:
        raise _fail(CommandLineError(f"--backend must be local, ray or slurm, got {choice.backend!r}"))
    if choice.backend == "slurm" and not package_installed("submitit"):
        raise _fail(CommandLineError('--backend slurm needs the submitit package: pip install -e ".[slurm]"'))
    missing = [tool for tool in ("sbatch", "srun") if shutil.which(tool) is None]
    if choice.backend == "slurm" and missing:
        raise _fail(CommandLineError(
            f"--backend slurm: no {' or '.join(missing)} on PATH; run from a Slurm login node"))
    share = choice.gpus_per_job
    if share is not None and share > 1 and not share.is_integer():
        raise _fail(CommandLineError(f"--gpus-per-job takes a share of one GPU (<= 1) or whole GPUs, got {share:g}"))
    return RunOptions(results=results, workers=workers, backend=backend, address=choice.address, force=force,
                      job_fn=job, argv=list(sys.argv), log_every_s=log_every, partition=choice.partition,
                      time_min=choice.time_min, cpus_per_job=choice.cpus_per_job, gpus_per_job=share)


def job_table(jobs: Sequence[Job], states: Sequence[str], limit: int) -> Table:
    """The dry-run table: one row per job (the first ``limit``; 0: all), short task names and one
    column per swept setting, narrow enough for an 80-column terminal."""
    swept = list(dict.fromkeys(key for job in jobs for key in job.variables if key != "toggle"))
    table = Table(box=box.SIMPLE_HEAD, pad_edge=False, show_edge=False)
    for column in ("#", "method", "task", "seed", *swept, "hash", "state"):
        table.add_column(escape(column), justify="right" if column in ("#", "seed") else "left")
    shown = list(zip(jobs, states, strict=True))[: limit or None]
    for index, (job, state) in enumerate(shown, start=1):
        values = [escape(format_value(job.variables[key])) if key in job.variables else "" for key in swept]
        table.add_row(str(index), job.method, short_task_name(job.task), str(job.seed), *values, job.short_hash, state)
    return table


def _print_plan(jobs: Sequence[Job], results: Path, duplicates: int, limit: int, workers: int) -> None:
    states = known_states(results, jobs)
    console.print(job_table(jobs, states, limit))
    if limit and len(jobs) > limit:
        console.print(f"... {len(jobs) - limit} more (--limit 0 shows all)")
    recipes = sorted({job.recipe for job in jobs}) or ["<recipe>"]
    console.print(f"run directories: {results}/{','.join(recipes)}/<method>/<task>/seed<k>-<hash8>/", highlight=False)
    console.print(grid_summary(jobs, states, duplicates), highlight=False)
    compute = estimate_line([job for job, state in zip(jobs, states, strict=True) if state != "done"], workers)
    if compute:
        console.print(escape(compute), highlight=False)


def _print_failure(row: JobRow, results: Path, label: str = "failed") -> None:
    # not wrapped at the console's width, so that the log's path stays whole in a piped or logged run
    console.print(f"[red]{label}[/red] {escape(f'{row.method} {row.task} seed {row.seed}: {row.error}')}\n"
                  f"       log: {escape(str(results / row.run_dir / 'log.txt'))}", highlight=False, soft_wrap=True)


def _finish(result: RunResult, results: Path) -> None:
    counts = result.counts
    console.print(f"{counts['done']} done, {counts['failed']} failed, {counts['queued']} queued, "
                  f"{counts['running']} running")
    for row in result.failed:
        _print_failure(row, results)
    if result.exit_code == ExitCode.INTERRUPTED:
        console.print("stopped; run the same command again to resume")
    raise typer.Exit(result.exit_code)


def run_command(
    recipe: Annotated[str | None, typer.Argument(help="recipe file, or a shipped recipe's name (default: quickstart)")] = None,
    set_: SetOption = [],
    methods: Annotated[list[str], typer.Option(
        help="only these methods of the recipe (repeat or comma-separate)")] = [],
    tasks: TasksOption = [],
    seeds: SeedsOption = [],
    results: ResultsOption = Path("results"),
    dry_run: DryRunOption = False,
    force: ForceOption = False,
    workers: WorkersOption = None,
    backend: BackendOption = "local",
    address: AddressOption = None,
    partition: PartitionOption = None,
    time_min: TimeOption = None,
    cpus_per_job: CpusOption = None,
    gpus_per_job: GpusPerJobOption = None,
    limit: LimitOption = 100,
    log_every: LogEveryOption = 60.0,
    job: JobOption = DEFAULT_JOB_FN,
) -> None:
    """Run every job of RECIPE that is not done yet (under any recipe); resumes after a crash or Ctrl-C."""
    try:
        _check_workers(workers)
        loaded, grid = plan(recipe, parse_selection(set_, methods, tasks, seeds))
        if dry_run:
            _print_plan(grid.jobs, results, grid.duplicates, limit, workers or loaded.spec.resources.workers)
            raise typer.Exit(ExitCode.OK)
        choice = BackendChoice(backend, address, partition, time_min, cpus_per_job, gpus_per_job)
        result = run_grid(loaded, grid.jobs, _options(results, workers, choice, force, job, log_every), console)
    except _BAD_INPUT as error:
        raise _fail(error) from None
    _finish(result, results)


def ablate_command(
    drop: Annotated[list[str], typer.Option(help="component(s) to drop: simsiam, tvd, inv (repeat or comma-separate)")] = [],
    add: Annotated[list[str], typer.Option(help="component(s) to add, a transfer such as dreamer + tvd")] = [],
    recipe: Annotated[str, typer.Option(help="recipe whose base method is ablated")] = DEFAULT_ABLATION_RECIPE,
    base: Annotated[str, typer.Option(help="base method of the recipe")] = "minco",
    tasks: TasksOption = [],
    seeds: SeedsOption = [],
    set_: SetOption = [],
    results: ResultsOption = Path("results"),
    dry_run: DryRunOption = False,
    force: ForceOption = False,
    workers: WorkersOption = None,
    backend: BackendOption = "local",
    address: AddressOption = None,
    partition: PartitionOption = None,
    time_min: TimeOption = None,
    cpus_per_job: CpusOption = None,
    gpus_per_job: GpusPerJobOption = None,
    limit: LimitOption = 100,
    log_every: LogEveryOption = 60.0,
    job: JobOption = DEFAULT_JOB_FN,
) -> None:
    """Run the variants of the base method without the dropped (or with the added) components, only what is not done yet."""
    try:
        _check_workers(workers)
        selection = parse_selection(set_, tasks=tasks, seeds=seeds)
        loaded = load_recipe(find_recipe(recipe))
        planned = ablation(loaded, split_values(drop), add=split_values(add), base=base, tasks=selection.tasks,
                           seeds=selection.seeds, sets=selection.sets)
        base_states = known_states(results, planned.base_jobs)
        console.print(f"compared with {len(planned.base_jobs)} {base} run(s), "
                      f"{base_states.count('done')} of them done")
        if dry_run:
            _print_plan(planned.variants.jobs, results, planned.variants.duplicates, limit,
                        workers or planned.recipe.spec.resources.workers)
            raise typer.Exit(ExitCode.OK)
        choice = BackendChoice(backend, address, partition, time_min, cpus_per_job, gpus_per_job)
        options = _options(results, workers, choice, force, job, log_every)
        result = run_grid(planned.recipe, planned.variants.jobs, options, console)
    except _BAD_INPUT as error:
        raise _fail(error) from None
    _finish(result, results)


def status_table(statuses: Sequence[JobStatus]) -> Table:
    """One row per job: state, swept values, environment step, last eval return, elapsed time, tries."""
    table = Table(box=box.SIMPLE_HEAD, pad_edge=False, show_edge=False, padding=(0, 1, 0, 0))
    for column in ("state", "recipe", "method", "task", "seed", "swept", "env step", "last eval", "elapsed", "tries"):
        table.add_column(column, justify="right" if column in ("seed", "env step", "last eval", "elapsed") else "left",
                         no_wrap=column not in ("recipe", "swept"))
    for status in statuses:
        row, colour = status.row, _STATE_COLOURS[status.state]
        table.add_row(
            f"[{colour}]{status.state}[/{colour}]", escape(row.recipe), escape(row.method),
            escape(short_task_name(row.task)), str(row.seed), escape(swept_text(status.variables)),
            escape(progress_text(status.progress).removesuffix(" steps")), eval_text(status.progress),
            format_duration(status.elapsed_s) if status.elapsed_s is not None else "-",
            f"{row.attempts}/{row.max_attempts}",
        )
    return table


_STATE_COLOURS = {"done": "green", "failed": "red", "running": "cyan", "stale": "magenta", "queued": "yellow"}


def status_command(
    results_argument: ResultsArgument = None,
    results_option: ResultsRootOption = None,
    recipe: Annotated[str | None, typer.Option(help="only the jobs of this recipe (by name)")] = None,
    stale_after: Annotated[float, typer.Option(
        min=0.0, help="seconds without a runner heartbeat after which a running job is shown as stale")] = 60.0,
) -> None:
    """Every job's state, swept values, env step, last eval and elapsed time; failures with error and log.

    Exit code 1 when some job failed. ``stale`` marks a running job whose runner is gone: the next
    ``minco run`` takes it over.
    """
    results = results_root(results_argument, results_option)
    try:
        statuses = job_statuses(results, recipe, stale_after_s=stale_after)
    except _BAD_INPUT as error:
        raise _fail(error) from None
    console.print(status_table(statuses))
    totals = {state: sum(status.state == state for status in statuses) for state in _STATE_COLOURS}
    console.print(", ".join(f"{count} {state}" for state, count in totals.items() if count or state != "stale"))
    for status in statuses:
        row = status.row
        if status.state == "failed" or (status.state == "queued" and row.error):
            _print_failure(row, results, "failed" if status.state == "failed" else "last error")
        elif status.stale_reason:
            console.print(f"[magenta]stale[/magenta] {escape(f'{row.method} {row.task} seed {row.seed}')}: "
                          f"{escape(status.stale_reason)}; `minco run` takes it over", highlight=False)
    raise typer.Exit(ExitCode.FAILED if totals["failed"] else ExitCode.OK)


def clean_command(
    results_argument: ResultsArgument = None,
    results_option: ResultsRootOption = None,
    replay: Annotated[bool, typer.Option("--replay", help="delete the replay of every finished run")] = False,
    checkpoints: Annotated[bool, typer.Option(
        "--checkpoints", help="delete the checkpoints of every finished run")] = False,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="say what would be deleted; delete nothing")] = False,
) -> None:
    """Free disk: the replay and/or checkpoints of finished runs (metrics, configs and logs stay)."""
    results = results_root(results_argument, results_option)
    if not (replay or checkpoints):
        raise _fail(CommandLineError("say what to delete: --replay and/or --checkpoints"))
    try:
        report = clean_runs(results, replay=replay, checkpoints=checkpoints, dry_run=dry_run)
    except _BAD_INPUT as error:
        raise _fail(error) from None
    verb = "would free" if dry_run else "freed"
    console.print(f"{len(report.removed)} director{'y' if len(report.removed) == 1 else 'ies'} of finished runs, "
                  f"{verb} {format_bytes(report.freed_bytes)}", highlight=False)
    if report.unfinished:
        console.print(f"{report.unfinished} unfinished run(s) left alone: they need their replay and checkpoint "
                      "to resume", highlight=False)


def bench_runner_command(
    jobs: Annotated[int, typer.Option(min=1, help="stand-in jobs in the queue")] = 20,
    job_seconds: Annotated[float, typer.Option(min=0.0, help="length of each stand-in job")] = 2.0,
    workers: Annotated[int, typer.Option(min=1, help="workers")] = 2,
) -> None:
    """Queue overhead per job and worker busy fraction over a queue of equal short stand-in jobs."""
    result = bench_runner(jobs=jobs, job_seconds=job_seconds, workers=workers)
    table = Table(title="runner overhead (local backend, stand-in jobs)")
    for column in ("jobs", "workers", "job length", "wall", "busy", "goal", "overhead / job", "goal"):
        table.add_column(column, justify="right")

    def mark(ok: bool) -> str:
        return "[green]met[/green]" if ok else "[red]missed[/red]"

    table.add_row(
        str(result.jobs), str(result.workers), f"{result.job_seconds:.2f} s", f"{result.wall_s:.1f} s",
        f"{result.busy_fraction:.1%}", f"{mark(result.busy_fraction >= BUSY_GOAL)} (>= {BUSY_GOAL:.0%})",
        f"{result.overhead_per_job_s:.3f} s", f"{mark(result.overhead_per_job_s < OVERHEAD_GOAL_S)} (< {OVERHEAD_GOAL_S:.0f} s)",
    )
    console.print(table)
    if result.failed:
        console.print(f"[red]{result.failed} stand-in job(s) failed[/red]")
