"""The report tables: Table I layout, ablations, Table II (a, b, c), aggregate statistics.

Each builder turns runs into :class:`~minco_cli.reports.grid.GridTable` objects; ``render``
formats them. Cells are mean +- sample std over seeds of the final return (``final`` module).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence

from .final import FinalSpec
from .grid import Cell, ColumnGroup, GridTable, IntervalCell, StatCell, TextCell, mark_best
from .grouping import (
    BASE_METHODS,
    SUITE_LABELS,
    RunGroup,
    Setting,
    describe_setting,
    group_runs,
    main_methods,
    ordered_methods,
    setting_of,
    suite_family,
    suite_sort_key,
    task_id_sort_key,
    task_sort_key,
    variants_by_base,
)
from .load import Run
from .paper import PaperNumbers
from .stats import (
    DEFAULT_BOOTSTRAP_REPS,
    NORMALISATION_NOTE,
    Aggregate,
    ScoresBySuite,
    bootstrap_aggregate,
    normalised_scores_by_suite,
    seed_stats,
)

MISSING_NOTE = "cells: mean ± sample std over seeds, (n) = seeds; bold = best mean in the row per suite; — = no run"
PARTIAL_NOTE = "† includes runs without summary.json (still going or stopped early): values so far"
APPROXIMATE_NOTE = "~ the paper's RePo numbers on standard DMC, read off the RePo paper's figures"
PAPER_NOTE = "Paper columns: the paper's Table I (results/paper/table1_returns.csv): one number per cell"


def build_report(
    runs: Sequence[Run],
    spec: FinalSpec,
    paper: PaperNumbers | None,
    bootstrap_reps: int = DEFAULT_BOOTSTRAP_REPS,
) -> list[GridTable]:
    """Every table the runs support, in report order: Table I, ablations, Table II, aggregates."""
    groups = group_runs(runs, paper)
    tables = build_main_tables(runs, groups, spec, paper)
    tables += build_ablation_tables(runs, groups, spec)
    hparams = build_hparams_table(runs, paper)
    if hparams is not None:
        tables.append(hparams)
    aggregate = build_aggregate_table(runs, groups, spec, bootstrap_reps)
    if aggregate is not None:
        tables.append(aggregate)
    return tables


def build_main_tables(
    runs: Sequence[Run],
    groups: dict[tuple[str, str], RunGroup],
    spec: FinalSpec,
    paper: PaperNumbers | None,
) -> list[GridTable]:
    """Table I layout per suite family: tasks as rows, (suite, method) columns, paper columns last."""
    methods = main_methods(run.method for run in runs)
    suites_by_family: dict[str, set[str]] = defaultdict(set)
    for run in runs:
        if run.method in methods:
            suites_by_family[suite_family(run.suite)].add(run.suite)
    tables = []
    for family in sorted(suites_by_family, key=suite_sort_key):
        suites = sorted(suites_by_family[family], key=suite_sort_key)
        family_runs = [run for run in runs if run.suite in suites and run.method in methods]
        columns = tuple(method for method in methods if any(run.method == method for run in family_runs))
        paper_suites = [suite for suite in suites if paper and _paper_has_suite(paper, suite)]
        table = GridTable(
            name=f"main-{family}",
            title=f"Final eval return, {' vs '.join(SUITE_LABELS.get(suite, suite) for suite in suites)}",
            row_header="task",
            groups=[ColumnGroup(SUITE_LABELS.get(suite, suite), columns) for suite in suites]
            + [ColumnGroup(f"Paper: {SUITE_LABELS.get(suite, suite)}", BASE_METHODS) for suite in paper_suites],
        )
        names = sorted({run.task_name for run in family_runs}, key=task_sort_key)
        for name in names:
            cells: list[Cell] = []
            for suite in suites:
                cells += mark_best([_stat_cell(groups.get((method, f"{suite}:{name}")), spec) for method in columns])
            for suite in paper_suites:
                cells += mark_best([_paper_cell(paper, f"{suite}:{name}", method) for method in BASE_METHODS])
            table.rows.append((name, cells))
        tasks = {f"{suite}:{name}" for suite in suites for name in names}
        table.notes = _cell_notes(table, _groups_in(groups, columns, tasks), spec)
        table.notes += [PAPER_NOTE] if paper_suites else []
        tables.append(table)
    return tables


def build_ablation_tables(
    runs: Sequence[Run], groups: dict[tuple[str, str], RunGroup], spec: FinalSpec
) -> list[GridTable]:
    """One table per paper method with variants: tasks as rows, the method then each variant."""
    tables = []
    for base, variants in variants_by_base(run.method for run in runs).items():
        columns = (base, *variants)
        tasks = sorted({task for method, task in groups if method in variants}, key=task_id_sort_key)
        table = GridTable(
            name=f"ablation-{base}",
            title=f"Ablation: {base} vs its variants (final eval return)",
            row_header="task",
            groups=[ColumnGroup("", columns)],
        )
        for task in tasks:
            table.rows.append((task, mark_best([_stat_cell(groups.get((method, task)), spec) for method in columns])))
        table.notes = _cell_notes(table, _groups_in(groups, columns, set(tasks)), spec)
        tables.append(table)
    return tables


def build_hparams_table(runs: Sequence[Run], paper: PaperNumbers | None) -> GridTable | None:
    """Table II: a, b, c of the time-varying KL weight per task, from the runs' config.json.

    One row per task and distinct (a, b, c) (a sweep gives several rows), next to the paper's.
    None when no run uses ``kl.schedule: tvd``.
    """
    by_row: dict[tuple[str, Setting], list[Run]] = defaultdict(list)
    for run in runs:
        if run.setting("kl.schedule") == "tvd":
            by_row[(run.task, setting_of(run))].append(run)
    if not by_row:
        return None
    table = GridTable(
        name="hparams",
        title="Time-varying KL weight beta = min(10^(a t - b), c) per task (Table II)",
        row_header="task",
        groups=[
            ColumnGroup("runs (config.json)", ("a", "b", "c", "methods", "runs")),
            ColumnGroup("Paper: Table II", ("a", "b", "c", "same")),
        ],
    )
    for task, setting in sorted(by_row, key=lambda key: (task_id_sort_key(key[0]), describe_setting(key[1]))):
        row_runs = by_row[(task, setting)]
        methods = ", ".join(sorted({run.method for run in row_runs}))
        cells: list[Cell] = [_number_cell(value) for value in setting]
        cells += [TextCell(methods), TextCell(str(len(row_runs)))]
        reference = paper.kl_for(task) if paper else None
        if reference is None:
            cells += [None, None, None, None]
        else:
            expected = (reference.a, reference.b, reference.c)
            cells += [_number_cell(value) for value in expected]
            cells.append(TextCell("yes" if _same_numbers(setting, expected) else "no"))
        table.rows.append((task, cells))
    table.notes = ["values read from each run's config.json (kl.a, kl.b, kl.c) for runs with kl.schedule = tvd"]
    return table


def build_aggregate_table(
    runs: Sequence[Run],
    groups: dict[tuple[str, str], RunGroup],
    spec: FinalSpec,
    bootstrap_reps: int = DEFAULT_BOOTSTRAP_REPS,
) -> GridTable | None:
    """IQM and mean of normalised final scores per method and suite, with 95% bootstrap CIs."""
    scores = normalised_scores_by_suite(groups, spec)
    if not scores:
        return None
    suites = sorted(scores, key=suite_sort_key)
    methods = ordered_methods({method for suite in suites for method in scores[suite]})
    table = GridTable(
        name="aggregate",
        title="Aggregate normalised score over tasks and seeds: IQM and mean [95% CI]",
        row_header="method",
        groups=[ColumnGroup(SUITE_LABELS.get(suite, suite), ("IQM", "mean", "tasks", "runs")) for suite in suites],
    )
    columns: list[list[Cell]] = []
    for suite in suites:
        estimates = {
            method: bootstrap_aggregate(list(per_task.values()), bootstrap_reps)
            for method, per_task in scores[suite].items()
        }
        columns.append(mark_best([_interval_cell(estimates, method, "iqm") for method in methods]))
        columns.append(mark_best([_interval_cell(estimates, method, "mean") for method in methods]))
        columns.append([TextCell(str(estimates[m].tasks)) if m in estimates else None for m in methods])
        columns.append([TextCell(str(estimates[m].runs)) if m in estimates else None for m in methods])
    table.rows = [(method, [column[row] for column in columns]) for row, method in enumerate(methods)]
    table.notes = [
        spec.describe(),
        NORMALISATION_NOTE,
        f"stratified bootstrap over runs within each task (rliable), {bootstrap_reps} resamples, percentile CIs; "
        "IQM = mean of the middle 50% of all runs' scores; mean = average over tasks of the mean over runs",
    ]
    table.notes += _task_set_notes(scores)
    return table


def _task_set_notes(scores: ScoresBySuite) -> list[str]:
    notes = []
    for suite, per_method in scores.items():
        task_sets = {method: frozenset(per_task) for method, per_task in per_method.items()}
        if len(set(task_sets.values())) > 1:
            notes.append(
                f"{SUITE_LABELS.get(suite, suite)}: methods cover different tasks, compare with care ("
                + "; ".join(f"{method}: tasks {len(tasks)}" for method, tasks in sorted(task_sets.items()))
                + ")"
            )
    return notes


def _groups_in(groups: dict[tuple[str, str], RunGroup], methods: Sequence[str], tasks: set[str]) -> list[RunGroup]:
    return [group for (method, task), group in sorted(groups.items()) if method in methods and task in tasks]


def _stat_cell(group: RunGroup | None, spec: FinalSpec) -> StatCell | None:
    stats = seed_stats(group.runs, spec) if group else None
    if stats is None:
        return None
    return StatCell(stats.mean, stats.std, stats.seeds, partial=stats.partial)


def _paper_cell(paper: PaperNumbers | None, task: str, method: str) -> StatCell | None:
    reference = paper.returns.get((task, method)) if paper else None
    if reference is None:
        return None
    return StatCell(reference.value, None, None, approximate=reference.approximate)


def _interval_cell(estimates: dict[str, Aggregate], method: str, statistic: str) -> IntervalCell | None:
    if method not in estimates:
        return None
    interval = getattr(estimates[method], statistic)
    return IntervalCell(interval.point, interval.low, interval.high)


def _number_cell(value: object) -> TextCell | None:
    if value is None:
        return None
    return TextCell(f"{value:g}" if isinstance(value, (int, float)) else str(value))


def _same_numbers(values: Setting, expected: tuple[float, ...]) -> bool:
    return all(
        isinstance(value, (int, float)) and math.isclose(value, reference, rel_tol=1e-9)
        for value, reference in zip(values, expected, strict=True)
    )


def _paper_has_suite(paper: PaperNumbers, suite: str) -> bool:
    return any(task.partition(":")[0] == suite for task, _ in paper.returns)


def _cell_notes(table: GridTable, used: Sequence[RunGroup], spec: FinalSpec) -> list[str]:
    """The legend of a return table plus what its cells left out."""
    cells = [cell for _, row in table.rows for cell in row if isinstance(cell, StatCell)]
    notes = [spec.describe(), MISSING_NOTE]
    if any(cell.partial for cell in cells):
        notes.append(PARTIAL_NOTE)
    if any(cell.approximate for cell in cells):
        notes.append(APPROXIMATE_NOTE)
    for group in used:
        if group.left_out:
            others = "; ".join(f"{description} (runs: {count})" for description, count in group.left_out)
            notes.append(
                f"{group.method} on {group.task}: cells use {describe_setting(group.setting)} "
                f"(runs: {len(group.runs)}); other settings left out: {others}"
            )
        without = [run for run in group.runs if seed_stats([run], spec) is None]
        if without:
            notes.append(
                f"{group.method} on {group.task}: {len(without)} run(s) without an evaluation in range, "
                f"not counted: {', '.join(sorted(run.path.name for run in without))}"
            )
    return notes
