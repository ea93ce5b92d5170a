"""``minco table`` / ``minco plot`` through Typer: output, warnings and exit codes."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import pytest
import typer
from reports_fabricate import FakeRun, constant_runs, write_runs
from typer.testing import CliRunner

from minco_cli.commands.reports import plot_command, table_command


@pytest.fixture
def cli() -> typer.Typer:
    app = typer.Typer()
    app.command("table")(table_command)
    app.command("plot")(plot_command)
    return app


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture
def small_root(tmp_path: Path) -> Path:
    root = tmp_path / "results"
    write_runs(root, constant_runs("minco", "dmc_distracted:walker-walk", [900, 950]))
    write_runs(root, constant_runs("dreamer", "dmc_distracted:walker-walk", [500]))
    broken = write_runs(root, [FakeRun("repo", "dmc_distracted:walker-walk", 0, [1.0])])[0]
    (broken / "config.json").write_text("{")
    return root


def test_missing_results_dir_exits_2(cli: typer.Typer, runner: CliRunner, tmp_path: Path) -> None:
    for command in (["table"], ["plot", "--kind", "curves"]):
        result = runner.invoke(cli, [*command, str(tmp_path / "nope")])
        assert result.exit_code == 2
        assert "does not exist" in result.output


def test_results_dir_without_runs_exits_2(cli: typer.Typer, runner: CliRunner, tmp_path: Path) -> None:
    result = runner.invoke(cli, ["table", str(tmp_path)])
    assert result.exit_code == 2 and "no runs" in result.output


def test_terminal_table_lists_skipped_runs(cli: typer.Typer, runner: CliRunner, small_root: Path) -> None:
    result = runner.invoke(cli, ["table", str(small_root), "--bootstrap-reps", "200"], env={"COLUMNS": "300"})
    assert result.exit_code == 0, result.output
    assert "925 ± 35 (2)" in result.output
    assert "skipped" in result.output and "config.json unreadable" in result.output


def test_csv_table_on_stdout(cli: typer.Typer, runner: CliRunner, small_root: Path) -> None:
    result = runner.invoke(cli, ["table", str(small_root), "--format", "csv", "--last", "1", "--bootstrap-reps", "200"])
    assert result.exit_code == 0
    rows = list(csv.DictReader(io.StringIO(result.stdout)))
    (minco,) = [
        row
        for row in rows
        if row["table"] == "main-dmc" and row["group"] == "Distracted DMC" and row["column"] == "minco"
    ]
    assert float(minco["value"]) == 925.0 and minco["seeds"] == "2"
    assert "skipped" in result.stderr and "skipped" not in result.stdout


def test_markdown_and_latex_tables(cli: typer.Typer, runner: CliRunner, small_root: Path) -> None:
    for table_format, marker in (("markdown", "| walker-walk |"), ("latex", r"\begin{tabular}")):
        result = runner.invoke(cli, ["table", str(small_root), "--format", table_format, "--at", "20000"])
        assert result.exit_code == 0 and marker in result.stdout


def test_plot_writes_files(cli: typer.Typer, runner: CliRunner, small_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "figures"
    result = runner.invoke(cli, ["plot", str(small_root), "--kind", "curves", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert (out / "curves_dmc_distracted.png").is_file() and "wrote" in result.stdout


def test_plot_with_nothing_to_draw_exits_1(
    cli: typer.Typer, runner: CliRunner, small_root: Path, tmp_path: Path
) -> None:
    result = runner.invoke(cli, ["plot", str(small_root), "--kind", "conflict", "--out", str(tmp_path / "figures")])
    assert result.exit_code == 1 and "grad_cosine" in result.stderr


def test_plot_unknown_task_exits_2(cli: typer.Typer, runner: CliRunner, small_root: Path, tmp_path: Path) -> None:
    result = runner.invoke(cli, ["plot", str(small_root), "--kind", "curves", "--task", "cheetah-run"])
    assert result.exit_code == 2 and "no runs of task cheetah-run" in result.output


def test_the_results_root_is_also_taken_as_an_option(cli: typer.Typer, runner: CliRunner, small_root: Path,
                                                      tmp_path: Path) -> None:
    options = ["--format", "csv", "--last", "1", "--bootstrap-reps", "200"]
    as_argument = runner.invoke(cli, ["table", str(small_root), *options])
    as_option = runner.invoke(cli, ["table", "--results", str(small_root), *options])
    assert as_argument.exit_code == 0 and "925" in as_argument.stdout
    assert as_option.exit_code == 0 and as_option.stdout == as_argument.stdout
    for command in ("table", "plot"):
        both = runner.invoke(cli, [command, str(small_root), "--results", str(tmp_path / "other")])
        assert both.exit_code == 2 and f"two results roots: {small_root} and --results {tmp_path / 'other'}" in both.output
