"""The report tables: Table I layout, ablations, Table II (a, b, c), aggregate statistics.

Each builder turns runs into :class:`~minco_cli.reports.grid.GridTable` objects; ``render``
formats them. A cell is one group of runs with identical settings (``grouping``): mean +- sample
std over its seeds of the final return (``final`` module). Every table says in its notes what its
numbers are and what they are not: split cells, runs left out, comparisons that are not like for
like with the paper's protocol, and confidence intervals that rest on fewer than 3 seeds.
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .final import FinalSpec, ends_before
from .grid import Cell, ColumnGroup, EndedCell, GridTable, IntervalCell, StatCell, TextCell, mark_best
from .grouping import (
    BASE_METHODS,
    SUITE_LABELS,
    GroupKey,
    RunGroup,
    Setting,
    describe_setting,
    group_runs,
    main_methods,
    ordered_labels,
    setting_of,
    split_notes,
    suite_family,
    suite_sort_key,
    task_id_sort_key,
    task_sort_key,
    variant_of,
    variants_by_base,
)
from .load import Run
from .paper import PAPER_PROTOCOL, PaperNumbers
from .settings import format_value, same_value
from .stats import (
    DEFAULT_BOOTSTRAP_REPS,
    MIN_CI_SEEDS,
    NORMALISATION_NOTE,
    Aggregate,
    Interval,
    bootstrap_aggregate,
    normalised_scores_by_suite,
    probability_of_improvement,
    seed_stats,
)

MISSING_NOTE = (
    "cells: mean ± sample std over seeds, (n) = distinct seeds; bold = best mean in the row per suite; — = no run"
)
PARTIAL_NOTE = "† includes runs without summary.json (still going or stopped early): values so far"
APPROXIMATE_NOTE = "~ the paper's RePo numbers on standard DMC, read off the RePo paper's figures"
PAPER_NOTE = "Paper columns: the paper's Table I (results/paper/table1_returns.csv): one number per cell"
# A variant's runs on a task that differ only in this key are a sweep of the constant KL weight
# (the paper's w/o-TVD variant is the best of several): ablations and aggregates show the best one.
SWEPT_WEIGHT_KEY = "kl.weight"
BEST_OF_SWEEP = "best of sweep"


def build_report(
    runs: Sequence[Run],
    spec: FinalSpec,
    paper: PaperNumbers | None,
    bootstrap_reps: int = DEFAULT_BOOTSTRAP_REPS,
    group_by: Sequence[str] = (),
) -> list[GridTable]:
    """Every table the runs support, in report order: Table I, ablations, Table II, aggregates.

    ``paper`` None leaves out every paper column (Table I's and Table II's).
    """
    groups = group_runs(runs, group_by)
    tables = build_main_tables(groups, spec, paper)
    swept, picks = (groups, {}) if SWEPT_WEIGHT_KEY in group_by else best_of_weight_sweeps(groups, spec)
    tables += build_ablation_tables(swept, spec, picks)
    hparams = build_hparams_table(runs, paper)
    if hparams is not None:
        tables.append(hparams)
    tables += build_aggregate_tables(swept, spec, bootstrap_reps, picks)
    return tables


@dataclass(frozen=True)
class SweepPick:
    """The constant KL weight a ``[best of sweep]`` group took on a task, and the weights tried there."""

    task: str
    weight: Any
    tried: tuple[Any, ...]


def best_of_weight_sweeps(
    groups: dict[GroupKey, RunGroup], spec: FinalSpec
) -> tuple[dict[GroupKey, RunGroup], dict[str, list[SweepPick]]]:
    """``groups`` with each variant's sweep of the constant KL weight on a task (two or more groups
    of ``kl.schedule: constant`` runs that differ only in ``kl.weight``) replaced by its group with
    the best mean final return, labelled ``<method> [best of sweep]``; and each such label's picks."""
    by_cell: dict[tuple[str, str], list[RunGroup]] = defaultdict(list)
    for group in groups.values():
        by_cell[(group.method, group.task)].append(group)
    chosen: dict[GroupKey, RunGroup] = {}
    picks: dict[str, list[SweepPick]] = defaultdict(list)
    for (method, task), cell in by_cell.items():
        scored = [(stats.mean, group) for group in cell if (stats := seed_stats(group.runs, spec)) is not None]
        if not _is_weight_sweep(cell) or not scored:
            chosen.update({(group.label, task): group for group in cell})
            continue
        best = max(scored, key=lambda pair: pair[0])[1]
        label = f"{method} [{BEST_OF_SWEEP}]"
        chosen[(label, task)] = dataclasses.replace(best, label=label)
        tried = tuple(sorted(group.runs[0].setting(SWEPT_WEIGHT_KEY) for group in cell))
        picks[label].append(SweepPick(task, best.runs[0].setting(SWEPT_WEIGHT_KEY), tried))
    return chosen, dict(picks)


def _is_weight_sweep(cell: Sequence[RunGroup]) -> bool:
    return (
        len(cell) > 1
        and variant_of(cell[0].method) is not None
        and all({key for key, _ in group.compared} == {SWEPT_WEIGHT_KEY} for group in cell)
        and all(run.setting("kl.schedule") == "constant" for group in cell for run in group.runs)
    )


def best_of_sweep_notes(picks: dict[str, list[SweepPick]], labels: Iterable[str]) -> list[str]:
    """What each ``[best of sweep]`` label among ``labels`` picked per task, and from which weights."""
    notes = []
    for label in dict.fromkeys(labels):
        listed = [
            f"{pick.task} {format_value(pick.weight)} (of {', '.join(format_value(value) for value in pick.tried)})"
            for pick in sorted(picks.get(label, []), key=lambda pick: task_id_sort_key(pick.task))
        ]
        if listed:
            notes.append(
                f"{label}: per task, the constant KL weight ({SWEPT_WEIGHT_KEY}) whose runs have the best mean final "
                f"return, picked on these same runs, as the paper reports its w/o-TVD variant: {'; '.join(listed)}"
            )
    return notes


def build_main_tables(groups: dict[GroupKey, RunGroup], spec: FinalSpec, paper: PaperNumbers | None) -> list[GridTable]:
    """Table I layout per suite family: tasks as rows, (suite, variant) columns, paper columns last."""
    methods = set(main_methods(group.method for group in groups.values()))
    main_groups = [group for group in groups.values() if group.method in methods]
    suites_by_family: dict[str, set[str]] = defaultdict(set)
    for group in main_groups:
        suite = group.task.partition(":")[0]
        suites_by_family[suite_family(suite)].add(suite)
    tables = []
    for family in sorted(suites_by_family, key=suite_sort_key):
        suites = sorted(suites_by_family[family], key=suite_sort_key)
        family_groups = [group for group in main_groups if group.task.partition(":")[0] in suites]
        columns = {
            suite: tuple(ordered_labels(group for group in family_groups if group.task.startswith(f"{suite}:")))
            for suite in suites
        }
        paper_suites = [suite for suite in suites if paper and _paper_has_suite(paper, suite)]
        table = GridTable(
            name=f"main-{family}",
            title=f"Final eval return, {' vs '.join(SUITE_LABELS.get(suite, suite) for suite in suites)}",
            row_header="task",
            groups=[ColumnGroup(SUITE_LABELS.get(suite, suite), columns[suite]) for suite in suites]
            + [ColumnGroup(f"Paper: {SUITE_LABELS.get(suite, suite)}", BASE_METHODS) for suite in paper_suites],
        )
        names = sorted({group.task.partition(":")[2] for group in family_groups}, key=task_sort_key)
        for name in names:
            cells: list[Cell] = []
            for suite in suites:
                row_groups = [groups.get((label, f"{suite}:{name}")) for label in columns[suite]]
                cells += mark_best([_stat_cell(group, spec) for group in row_groups])
            for suite in paper_suites:
                cells += mark_best([_paper_cell(paper, f"{suite}:{name}", method) for method in BASE_METHODS])
            table.rows.append((name, cells))
        table.notes = _cell_notes(table, family_groups, spec)
        if paper_suites:
            table.notes.append(PAPER_NOTE)
            table.notes += protocol_notes(
                [group for group in family_groups if group.task.partition(":")[0] in paper_suites]
            )
        tables.append(table)
    return tables


def build_ablation_tables(
    groups: dict[GroupKey, RunGroup], spec: FinalSpec, picks: dict[str, list[SweepPick]] | None = None
) -> list[GridTable]:
    """One table per paper method with variants: tasks as rows, the method's groups then each variant's
    (``picks``: what the ``[best of sweep]`` groups chose, for the notes)."""
    tables = []
    for base, variants in variants_by_base(group.method for group in groups.values()).items():
        tasks = sorted({group.task for group in groups.values() if group.method in variants}, key=task_id_sort_key)
        used = [group for group in groups.values() if group.method in (base, *variants) and group.task in tasks]
        columns = tuple(ordered_labels(used))
        table = GridTable(
            name=f"ablation-{base}",
            title=f"Ablation: {base} vs its variants (final eval return)",
            row_header="task",
            groups=[ColumnGroup("", columns)],
        )
        for task in tasks:
            table.rows.append((task, mark_best([_stat_cell(groups.get((label, task)), spec) for label in columns])))
        table.notes = _cell_notes(table, used, spec) + best_of_sweep_notes(picks or {}, columns)
        tables.append(table)
    return tables


def build_hparams_table(runs: Sequence[Run], paper: PaperNumbers | None) -> GridTable | None:
    """Table II: a, b, c of the time-varying KL weight per task, from the runs' config.json.

    One row per task and distinct (a, b, c) (a sweep gives several rows), next to the paper's
    when ``paper`` is given. None when no run uses ``kl.schedule: tvd``.
    """
    by_row: dict[tuple[str, Setting], list[Run]] = defaultdict(list)
    for run in runs:
        # the random preset carries the default KL settings but trains nothing
        if run.setting("kl.schedule") == "tvd" and run.setting("behavior.policy") != "uniform_random":
            by_row[(run.task, setting_of(run))].append(run)
    if not by_row:
        return None
    table = GridTable(
        name="hparams",
        title="Time-varying KL weight beta = min(10^(a t - b), c) per task (Table II)",
        row_header="task",
        groups=[ColumnGroup("runs (config.json)", ("a", "b", "c", "methods", "runs"))]
        + ([ColumnGroup("Paper: Table II", ("a", "b", "c", "same"))] if paper else []),
    )
    for task, setting in sorted(by_row, key=lambda key: (task_id_sort_key(key[0]), describe_setting(key[1]))):
        row_runs = by_row[(task, setting)]
        methods = ", ".join(sorted({run.method for run in row_runs}))
        cells: list[Cell] = [_number_cell(value) for value in setting]
        cells += [TextCell(methods), TextCell(str(len(row_runs)))]
        if paper:
            cells += _paper_kl_cells(paper, task, setting)
        table.rows.append((task, cells))
    table.notes = ["values read from each run's config.json (kl.a, kl.b, kl.c) for runs with kl.schedule = tvd"]
    return table


def _paper_kl_cells(paper: PaperNumbers, task: str, setting: Setting) -> list[Cell]:
    reference = paper.kl_for(task)
    if reference is None:
        return [None, None, None, None]
    expected = (reference.a, reference.b, reference.c)
    same = all(same_value(value, wanted) for value, wanted in zip(setting, expected, strict=True))
    return [*(_number_cell(value) for value in expected), TextCell("yes" if same else "no")]


def build_aggregate_tables(
    groups: dict[GroupKey, RunGroup],
    spec: FinalSpec,
    bootstrap_reps: int = DEFAULT_BOOTSTRAP_REPS,
    picks: dict[str, list[SweepPick]] | None = None,
) -> list[GridTable]:
    """Per suite: IQM, median, mean, optimality gap of normalised final scores and the probability
    of improvement over the reference method, each with a 95% stratified-bootstrap CI (``picks``:
    what the ``[best of sweep]`` groups chose, for the notes)."""
    scores = normalised_scores_by_suite(groups.values(), spec)
    tables = []
    for suite in sorted(scores, key=suite_sort_key):
        per_label = scores[suite]
        labels = ordered_labels(group for group in groups.values() if group.label in per_label)
        reference = "minco" if "minco" in per_label else labels[0]
        estimates = {label: bootstrap_aggregate(list(per_label[label].values()), bootstrap_reps) for label in labels}
        improvements = {
            label: probability_of_improvement(per_label[reference], per_label[label], bootstrap_reps)
            for label in labels
            if label != reference
        }
        statistics = ("IQM", "median", "mean", "optimality gap")
        table = GridTable(
            name=f"aggregate-{suite}",
            title=f"{SUITE_LABELS.get(suite, suite)}: aggregate normalised score over tasks and seeds [95% CI]",
            row_header="method",
            groups=[ColumnGroup("", (*statistics, f"P({reference} > row)", "tasks", "runs"))],
        )
        columns: list[list[Cell]] = [
            mark_best([_interval_cell(estimates[label], statistic) for label in labels]) for statistic in statistics[:3]
        ]
        # A smaller optimality gap is better: it is not bolded, as "best" here means the largest.
        columns.append([_interval_cell(estimates[label], "optimality gap") for label in labels])
        columns.append([_interval(improvements.get(label)) for label in labels])
        columns.append([TextCell(str(estimates[label].tasks)) for label in labels])
        columns.append([TextCell(str(estimates[label].runs)) for label in labels])
        table.rows = [(label, [column[row] for column in columns]) for row, label in enumerate(labels)]
        table.notes = [
            spec.describe(),
            NORMALISATION_NOTE,
            f"stratified bootstrap over runs within each task (rliable), {bootstrap_reps} resamples, percentile "
            "CIs; IQM = mean of the middle 50% of all runs' scores; median and mean = over tasks of each task's "
            "mean; optimality gap = mean shortfall below 1 (lower is better); "
            f"P({reference} > row) = probability that a run of {reference} scores above a run of the row's method "
            "on a task, averaged over the tasks both ran",
        ]
        table.notes += _task_set_notes(suite, per_label) + _few_seeds_notes(estimates)
        table.notes += best_of_sweep_notes(picks or {}, labels)
        tables.append(table)
    return tables


def _few_seeds_notes(estimates: dict[str, Aggregate]) -> list[str]:
    few = {label: estimate.fewest_runs for label, estimate in estimates.items() if estimate.fewest_runs < MIN_CI_SEEDS}
    if not few:
        return []
    listed = "; ".join(f"{label}: {runs}" for label, runs in few.items())
    return [
        f"warning: some CIs rest on fewer than {MIN_CI_SEEDS} seeds on a task (fewest seeds per task: {listed}); "
        "a bootstrap over so few runs understates the uncertainty"
    ]


def _task_set_notes(suite: str, per_label: dict[str, dict[str, np.ndarray]]) -> list[str]:
    task_sets = {label: frozenset(per_task) for label, per_task in per_label.items()}
    if len(set(task_sets.values())) <= 1:
        return []
    return [
        f"{SUITE_LABELS.get(suite, suite)}: methods cover different tasks, compare with care ("
        + "; ".join(f"{label}: tasks {len(tasks)}" for label, tasks in sorted(task_sets.items()))
        + ")"
    ]


def protocol_notes(groups: Iterable[RunGroup]) -> list[str]:
    """Where the runs beside the paper columns differ from the protocol behind those numbers."""
    differing: dict[str, set[str]] = defaultdict(set)
    paper_values = {setting.key: setting.value for setting in PAPER_PROTOCOL}
    for group in groups:
        suite = group.task.partition(":")[0]
        run = group.runs[0]  # a group's runs share their settings
        for setting in PAPER_PROTOCOL:
            value = run.setting(setting.key)
            value = setting.when_absent if value is None else value
            if suite in setting.suites and value is not None and not same_value(value, setting.value):
                differing[setting.key].add(format_value(value))
    if not differing:
        return []
    listed = "; ".join(
        f"{key}={', '.join(sorted(values, key=_numeric_first))} (paper: {format_value(paper_values[key])})"
        for key, values in differing.items()
    )
    return [f"not like for like with the paper columns: runs here use {listed}"]


def _numeric_first(text: str) -> tuple[int, float, str]:
    """Sort key for value texts: numbers by value, then other text."""
    try:
        return (0, float(text), "")
    except ValueError:
        return (1, 0.0, text)


def _stat_cell(group: RunGroup | None, spec: FinalSpec) -> StatCell | EndedCell | None:
    if group is None:
        return None
    stats = seed_stats(group.runs, spec)
    if stats is None:
        ended = sum(ends_before(run, spec) for run in group.runs)
        return EndedCell(ended) if ended else None
    return StatCell(stats.mean, stats.std, stats.seeds, partial=stats.partial, ended=stats.ended > 0)


def _paper_cell(paper: PaperNumbers | None, task: str, method: str) -> StatCell | None:
    reference = paper.returns.get((task, method)) if paper else None
    if reference is None:
        return None
    return StatCell(reference.value, None, None, approximate=reference.approximate)


def _interval_cell(estimate: Aggregate, statistic: str) -> IntervalCell:
    interval = {
        "IQM": estimate.iqm,
        "median": estimate.median,
        "mean": estimate.mean,
        "optimality gap": estimate.optimality_gap,
    }[statistic]
    return IntervalCell(interval.point, interval.low, interval.high)


def _interval(interval: Interval | None) -> IntervalCell | None:
    return None if interval is None else IntervalCell(interval.point, interval.low, interval.high)


def _number_cell(value: object) -> TextCell | None:
    if value is None:
        return None
    return TextCell(format_value(value))


def _paper_has_suite(paper: PaperNumbers, suite: str) -> bool:
    return any(task.partition(":")[0] == suite for task, _ in paper.returns)


def _cell_notes(table: GridTable, used: Sequence[RunGroup], spec: FinalSpec) -> list[str]:
    """The legend of a return table plus what its cells split apart or left out."""
    cells = [cell for _, row in table.rows for cell in row]
    stat_cells = [cell for cell in cells if isinstance(cell, StatCell)]
    notes = [spec.describe(), MISSING_NOTE]
    if any(cell.partial for cell in stat_cells):
        notes.append(PARTIAL_NOTE)
    if any(cell.approximate for cell in stat_cells):
        notes.append(APPROXIMATE_NOTE)
    notes += split_notes(used)
    ended = [(group, run) for group in used for run in group.runs if ends_before(run, spec)]
    if ended and spec.at_step is not None:
        listed = ", ".join(
            f"{group.label} on {group.task} seed {run.seed} (last eval {int(run.evals.env_steps[-1]):,})"
            for group, run in ended
        )
        notes.append(
            f"‡ env step {spec.at_step:,} (--at) lies past the last evaluation of {len(ended)} run(s), left out of "
            f"their cells rather than filled from an earlier step (—‡: no run of the cell reaches it): {listed}"
        )
    for group in used:
        without = [run for run in group.runs if seed_stats([run], spec) is None and not ends_before(run, spec)]
        if without:
            notes.append(
                f"{group.label} on {group.task}: {len(without)} run(s) without an evaluation in range, "
                f"not counted: {', '.join(sorted(run.path.name for run in without))}"
            )
    return notes
