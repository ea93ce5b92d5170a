"""Cells are groups of identical settings; filters select runs; warnings say what a number is not."""

from __future__ import annotations

import csv
import io
import json
import shutil
from pathlib import Path

import pytest
import typer
from reports_fabricate import TEST_REPS, FakeRun, config_hash, constant_runs, write_runs
from typer.testing import CliRunner

from minco_cli.commands.reports import plot_command, table_command
from minco_cli.reports import (
    BadSelectionError,
    FinalSpec,
    PlotKind,
    Selection,
    load_results,
    plot_report,
    table_report,
)
from minco_cli.reports.grid import EndedCell, GridTable, StatCell
from minco_cli.runner.expand import Job
from minco_cli.runner.queue import JobQueue

TASK = "dmc_distracted:cartpole-swingup"
# Two small recipes of different settings, as a new user would run them side by side.
QUICK = {"schedule.total_env_steps": 40_000, "env.time_limit": 500, "network.cnn_depth": 32, "schedule.batch_size": 50}
SMALL = {"schedule.total_env_steps": 40_000, "env.time_limit": 500, "network.cnn_depth": 8, "schedule.batch_size": 8}


def _table(tables: list[GridTable], name: str) -> GridTable:
    (table,) = [table for table in tables if table.name == name]
    return table


def _row(table: GridTable, row: str) -> dict[str, object]:
    """The cells of the runs' own first column group (not the paper's), by column label."""
    columns = table.groups[0].columns
    return dict(zip(columns, dict(table.rows)[row][: len(columns)], strict=True))


def _two_recipes(root: Path) -> None:
    write_runs(root, constant_runs("minco", TASK, [36, 36], recipe="quick", settings=QUICK))
    write_runs(root, constant_runs("minco", TASK, [14, 18], recipe="small", settings=SMALL))
    write_runs(root, constant_runs("dreamer", TASK, [30], recipe="quick", settings=QUICK))


def test_mixed_settings_are_split_into_variants_with_their_own_seed_counts(tmp_path: Path) -> None:
    _two_recipes(tmp_path)
    main = _table(table_report(tmp_path, bootstrap_reps=TEST_REPS).tables, "main-dmc")
    row = _row(main, "cartpole-swingup")
    quick = row["minco [network.cnn_depth=32, schedule.batch_size=50]"]
    small = row["minco [network.cnn_depth=8, schedule.batch_size=8]"]
    assert isinstance(quick, StatCell) and isinstance(small, StatCell)
    assert (quick.mean, quick.seeds) == (36.0, 2) and (small.mean, small.seeds) == (16.0, 2)
    assert "minco" not in row  # a tie: neither set is "the" minco
    assert any("runs differ in network.cnn_depth, schedule.batch_size" in note for note in main.notes)


def test_runs_that_differ_only_in_how_they_were_executed_pool_into_one_cell(tmp_path: Path) -> None:
    execution = [
        {"device": "cuda", "threads": 8, "replay.prefetch": "on", "replay.keep": "always", "replay.storage": "memory"},
        {"device": "cpu", "threads": 2, "replay.prefetch": "off", "replay.keep": "never", "replay.storage": "memmap"},
    ]
    for seed, (final, settings) in enumerate(zip([10.0, 20.0], execution)):
        write_runs(tmp_path, [FakeRun("minco", TASK, seed, [final], settings=settings)])
    cell = _row(_table(table_report(tmp_path, bootstrap_reps=TEST_REPS).tables, "main-dmc"), "cartpole-swingup")["minco"]
    assert isinstance(cell, StatCell) and (cell.seeds, cell.mean) == (2, 15.0)


def test_random_runs_that_differ_only_in_settings_a_random_policy_does_not_read_pool(tmp_path: Path) -> None:
    random_policy = {"behavior.policy": "uniform_random"}
    # the two recipes differ in the network and the batch, which a random policy never reads
    write_runs(tmp_path, [FakeRun("random", TASK, 0, [10.0], recipe="quick", settings={**QUICK, **random_policy})])
    write_runs(tmp_path, [FakeRun("random", TASK, 1, [20.0], recipe="small", settings={**SMALL, **random_policy})])
    # the same seed again under another KL schedule: the same run, counted once
    write_runs(tmp_path, [FakeRun("random", TASK, 1, [20.0], recipe="other", settings={**SMALL, **random_policy}, kl={"a": 1.0})])
    # another episode length is another experiment
    longer = {**SMALL, **random_policy, "env.time_limit": 1000}
    write_runs(tmp_path, [FakeRun("random", TASK, 0, [50.0], recipe="long", settings=longer)])
    report = table_report(tmp_path, FinalSpec(last_k=1), bootstrap_reps=TEST_REPS)
    row = _row(_table(report.tables, "main-dmc"), "cartpole-swingup")
    pooled, long = row["random"], row["random [env.time_limit=1000]"]  # the larger variant keeps the plain name
    assert isinstance(pooled, StatCell) and (pooled.seeds, pooled.mean) == (2, 15.0)
    assert isinstance(long, StatCell) and (long.seeds, long.mean) == (1, 50.0)
    assert any("duplicate run (random" in warning for warning in report.results.warnings)
    # a learned policy reads them all: the same two recipes stay apart
    _two_recipes(tmp_path)
    minco = _row(_table(table_report(tmp_path, bootstrap_reps=TEST_REPS).tables, "main-dmc"), "cartpole-swingup")
    assert "minco [network.cnn_depth=32, schedule.batch_size=50]" in minco


def test_fabricated_small_recipe_settings_are_in_the_config(tmp_path: Path) -> None:
    # The split above rests on these keys reaching config.json (defaults of the fabricator otherwise).
    write_runs(tmp_path, constant_runs("minco", TASK, [1], settings=SMALL))
    (run,) = load_results(tmp_path).runs
    assert (run.setting("network.cnn_depth"), run.setting("env.time_limit")) == (8, 500)


def test_same_seed_and_settings_twice_is_a_duplicate_not_a_sample(tmp_path: Path) -> None:
    (original,) = write_runs(tmp_path, [FakeRun("minco", TASK, 0, [10.0, 20.0], recipe="a")])
    copy = tmp_path / "b" / original.relative_to(tmp_path / "a")
    shutil.copytree(original, copy)
    write_runs(tmp_path, [FakeRun("minco", TASK, 1, [30.0, 40.0], recipe="a")])
    report = table_report(tmp_path, FinalSpec(last_k=1), bootstrap_reps=TEST_REPS)
    cell = _row(_table(report.tables, "main-dmc"), "cartpole-swingup")["minco"]
    assert isinstance(cell, StatCell) and (cell.seeds, cell.mean) == (2, 30.0)
    assert any("duplicate run (minco" in warning and "counted once" in warning for warning in report.results.warnings)


def test_recipe_finds_runs_deduplicated_into_another_recipes_folder(tmp_path: Path) -> None:
    shared = FakeRun("minco", TASK, 0, [10.0], recipe="first")
    only_second = FakeRun("minco", TASK, 1, [20.0], recipe="second")
    only_first = FakeRun("dreamer", TASK, 0, [5.0], recipe="first")
    write_runs(tmp_path, [shared, only_second, only_first])
    queue = JobQueue(tmp_path)
    try:
        # The runner trains a job once: "second" lists the shared job, whose directory is under first/.
        queue.enqueue([_job(shared, "first"), _job(only_first, "first")], max_attempts=1)
        queue.enqueue([_job(shared, "second"), _job(only_second, "second")], max_attempts=1)
    finally:
        queue.close()
    runs = table_report(tmp_path, selection=Selection(recipe="second"), bootstrap_reps=TEST_REPS).results.runs
    assert sorted((run.method, run.seed, run.path.parts[-4]) for run in runs) == [
        ("minco", 0, "first"),
        ("minco", 1, "second"),
    ]


def _job(run: FakeRun, recipe: str) -> Job:
    digest = config_hash(run)
    directory = f"{run.recipe}/{run.method}/{run.task.replace(':', '_')}/seed{run.seed}-{digest[:8]}"
    return Job(recipe, run.method, run.method, run.task, run.seed, {}, {}, digest, directory)


def test_where_selects_and_group_by_splits(tmp_path: Path) -> None:
    for c, finals in ((0.1, [100, 120]), (0.2, [300, 320])):
        write_runs(tmp_path, constant_runs("minco", TASK, finals, kl={"schedule": "tvd", "a": 8e-5, "b": 5, "c": c}))
    write_runs(
        tmp_path, constant_runs("minco", TASK, [500, 520, 540], kl={"schedule": "tvd", "a": 8e-5, "b": 5, "c": 0.3})
    )
    selected = table_report(tmp_path, selection=Selection(where=(("kl.c", 0.2),)), bootstrap_reps=TEST_REPS)
    cell = _row(_table(selected.tables, "main-dmc"), "cartpole-swingup")["minco"]
    assert isinstance(cell, StatCell) and (cell.mean, cell.seeds) == (310.0, 2)
    grouped = table_report(tmp_path, group_by=("kl.c",), bootstrap_reps=TEST_REPS)
    row = _row(_table(grouped.tables, "main-dmc"), "cartpole-swingup")
    assert {label: cell.mean for label, cell in row.items() if isinstance(cell, StatCell)} == {
        "minco [kl.c=0.1]": 110.0,
        "minco [kl.c=0.2]": 310.0,
        "minco [kl.c=0.3]": 520.0,
    }


def test_at_past_a_runs_last_evaluation_is_marked_not_filled(tmp_path: Path) -> None:
    write_runs(tmp_path, [FakeRun("minco", TASK, seed, [1.0, 2.0, 3.0, 4.0, 5.0]) for seed in range(2)])
    write_runs(
        tmp_path, [FakeRun("minco", TASK, 2, [1.0, 2.0], finished=False, settings={"schedule.total_env_steps": 40_000})]
    )
    write_runs(tmp_path, [FakeRun("dreamer", TASK, 0, [7.0, 8.0])])
    main = _table(table_report(tmp_path, FinalSpec(at_step=30_000), bootstrap_reps=TEST_REPS).tables, "main-dmc")
    row = _row(main, "cartpole-swingup")
    minco = row["minco"]
    # Seed 2 stopped at 10k: left out of the 30k cell, which is marked; not filled from 10k.
    assert isinstance(minco, StatCell) and (minco.mean, minco.seeds, minco.ended) == (4.0, 2, True)
    assert row["dreamer"] == EndedCell(1)
    assert any(
        note.startswith("‡ env step 30,000 (--at) lies past the last evaluation of 2 run(s)") for note in main.notes
    )


def test_failed_runs_appear_nowhere(tmp_path: Path) -> None:
    write_runs(tmp_path, constant_runs("minco", TASK, [36]))
    write_runs(tmp_path, [FakeRun("dreamer", TASK, 0, [], finished=False)])  # a failed `minco train`
    write_runs(tmp_path, [FakeRun("repo", "dmc_distracted:walker-walk", 0, [], finished=False)])
    report = table_report(tmp_path, bootstrap_reps=TEST_REPS)
    main = _table(report.tables, "main-dmc")
    assert [label for label, _ in main.rows] == ["cartpole-swingup"]
    assert main.groups[0].columns == ("minco",)
    assert len(report.results.skipped) == 2
    outcome = plot_report(tmp_path, PlotKind.curves, tmp_path / "out").outcome
    assert [path.name for path in outcome.paths] == ["curves_dmc_distracted.png", "curves_dmc_distracted.pdf"]


def test_only_failed_runs_exit_1_and_list_them(tmp_path: Path) -> None:
    write_runs(tmp_path, [FakeRun("dreamer", TASK, 0, [], finished=False)])
    app = typer.Typer()
    app.command("table")(table_command)
    app.command("plot")(plot_command)
    for command in (["table"], ["plot", "--out", str(tmp_path / "out")]):
        result = CliRunner().invoke(app, [*command, str(tmp_path)])
        assert result.exit_code == 1, result.output
        assert "no evaluation logged" in result.stderr and "nothing to report" in result.stderr
    assert not (tmp_path / "out").exists()


def test_protocol_notes_beside_the_paper_columns(tmp_path: Path) -> None:
    _two_recipes(tmp_path)
    main = _table(table_report(tmp_path, bootstrap_reps=TEST_REPS).tables, "main-dmc")
    (note,) = [note for note in main.notes if note.startswith("not like for like")]
    assert note == (
        "not like for like with the paper columns: runs here use schedule.total_env_steps=40000 (paper: 1000000); "
        "env.time_limit=500 (paper: 1000)"
    )


def test_no_paper_drops_every_paper_column(tmp_path: Path) -> None:
    _two_recipes(tmp_path)
    tables = table_report(tmp_path, include_paper=False, bootstrap_reps=TEST_REPS).tables
    labels = [group.label for table in tables for group in table.groups]
    assert labels and not any(label.startswith("Paper") for label in labels)
    assert not any("paper" in note for table in tables for note in table.notes)


@pytest.fixture
def cli() -> typer.Typer:
    app = typer.Typer()
    app.command("table")(table_command)
    app.command("plot")(plot_command)
    return app


def test_long_csv_has_one_row_per_run_and_evaluation(cli: typer.Typer, tmp_path: Path) -> None:
    _two_recipes(tmp_path)
    result = CliRunner().invoke(cli, ["table", str(tmp_path), "--format", "csv", "--long"])
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader(io.StringIO(result.stdout)))
    assert len(rows) == 5 * 5  # five runs, five evaluations each
    small = [row for row in rows if row["config.network.cnn_depth"] == "8"]
    assert len(small) == 10 and {row["variant"] for row in small} == {
        "minco [network.cnn_depth=8, schedule.batch_size=8]"
    }
    last = [row for row in small if row["env_step"] == "40000"]
    assert sorted(float(row["eval_return"]) for row in last) == [14.0, 18.0]
    assert {float(row["normalised_score"]) for row in last} == {14.0 / 500, 18.0 / 500}


def test_filter_errors_exit_2(cli: typer.Typer, tmp_path: Path) -> None:
    _two_recipes(tmp_path)
    cases = {
        ("--where", "kl.z=1"): "--where kl.z: no run has this config key; did you mean",
        ("--where", "kl.c"): "expected KEY=VALUE",
        ("--where", "kl.c=0.5"): "no run matches (values present: 0.15)",
        ("--group-by", "network.depth"): "--group-by network.depth: no run has this config key",
        ("--method", "planet"): "no runs of method planet (present: dreamer, minco)",
        ("--recipe", "no-such-recipe"): "--recipe no-such-recipe",
        ("--long",): "--long needs --format csv",
    }
    for options, message in cases.items():
        result = CliRunner().invoke(cli, ["table", str(tmp_path), *options])
        assert result.exit_code == 2, (options, result.output)
        assert message in result.stderr, (options, result.stderr)


def test_table_through_the_cli_prints_split_cells(cli: typer.Typer, tmp_path: Path) -> None:
    _two_recipes(tmp_path)
    result = CliRunner().invoke(
        cli, ["table", str(tmp_path), "--format", "markdown", "--bootstrap-reps", "100", "--method", "minco"]
    )
    assert result.exit_code == 0, result.output
    assert "**36 ± 0** (2)" in result.stdout and "16 ± 3 (2)" in result.stdout
    assert "reported as 2 separate variants, not pooled" in result.stdout


def test_recipe_without_a_queue_is_read_from_its_expansion(tmp_path: Path) -> None:
    from minco_cli.runner.api import plan

    _, grid = plan("quickstart")
    job = grid.jobs[0]
    # The job's run, trained under another recipe's folder (the runner dedups by config hash).
    run_dir = tmp_path / "elsewhere" / job.method / "run" / f"seed{job.seed}-{job.short_hash}"
    run_dir.mkdir(parents=True)
    (run_dir / "config.json").write_text(json.dumps(job.config))
    (run_dir / "job.json").write_text(json.dumps({"recipe": "elsewhere", "hash": job.hash}))
    eval_line = {"kind": "eval", "env_step": 0, "agent_step": 0, "wall_time": 0.0, "eval_return": 12.0}
    (run_dir / "metrics.jsonl").write_text(json.dumps(eval_line) + "\n")
    write_runs(tmp_path, constant_runs(job.method, job.task, [50, 60]))  # same method and task, not the recipe's
    runs = table_report(tmp_path, selection=Selection(recipe="quickstart"), bootstrap_reps=TEST_REPS).results.runs
    assert [run.path for run in runs] == [run_dir]
    with pytest.raises(BadSelectionError, match=f"--recipe quickstart: none of its {len(grid.jobs)} jobs has a run"):
        table_report(tmp_path / "fabricated", selection=Selection(recipe="quickstart"))


def test_repeated_where_and_task_short_name_through_the_cli(cli: typer.Typer, tmp_path: Path) -> None:
    _two_recipes(tmp_path)
    options = ["--where", "env.time_limit=500", "--where", "network.cnn_depth=8", "--task", "cartpole-swingup"]
    result = CliRunner().invoke(cli, ["table", str(tmp_path), "--format", "csv", "--long", *options])
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader(io.StringIO(result.stdout)))
    # Only the small recipe's two minco runs pass both filters; alone, they are not split.
    assert {(row["variant"], row["seed"]) for row in rows} == {("minco", "0"), ("minco", "1")}
