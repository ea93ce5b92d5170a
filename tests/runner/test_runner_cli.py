"""The commands as a user sees them: output, messages and exit codes 0 / 1 / 2."""

from __future__ import annotations

from pathlib import Path

from cli_app import app
from runner_helpers import JOBS, toy_recipe
from typer.testing import CliRunner

cli = CliRunner(env={"COLUMNS": "400"})  # no wrapping of long messages and paths


def test_dry_run_prints_the_table_and_count_and_writes_nothing(write_recipe, tmp_path: Path) -> None:
    results = tmp_path / "results"
    outcome = cli.invoke(app, ["run", str(write_recipe(toy_recipe(seeds=3))), "--results", str(results), "--dry-run"])
    assert outcome.exit_code == 0, outcome.output
    assert "6 job(s), 0 already done, 6 to run" in outcome.output and "dreamer" in outcome.output
    assert not results.exists()


def test_bad_input_exits_2_with_the_message(write_recipe, tmp_path: Path) -> None:
    outcome = cli.invoke(app, ["run", str(write_recipe("methods: [minko]\ntasks: [toy:reach]\n"))])
    assert outcome.exit_code == 2
    assert "methods[0].preset" in outcome.output and "minco" in outcome.output
    assert cli.invoke(app, ["run", str(tmp_path / "missing.yaml")]).exit_code == 2
    assert cli.invoke(app, ["run", "quickstart", "--backend", "slurm"]).exit_code == 2
    assert cli.invoke(app, ["status", str(tmp_path / "nothing-here")]).exit_code == 2


def test_missing_videos_are_bad_input(write_recipe, tmp_path: Path) -> None:
    recipe = write_recipe("methods: [minco]\ntasks: [toy:reach]\nvideos: {train: no/such/clips}\n")
    outcome = cli.invoke(app, ["run", str(recipe), "--results", str(tmp_path / "results")])
    assert outcome.exit_code == 2 and "no videos at" in outcome.output


def test_run_and_status_report_failures_with_log_paths(write_recipe, tmp_path: Path) -> None:
    results = tmp_path / "results"
    recipe = write_recipe(toy_recipe(seeds=1, extra="resources: {max_attempts: 1}\n"))
    outcome = cli.invoke(app, ["run", str(recipe), "--results", str(results), "--job", f"{JOBS}:raising_job"])
    assert outcome.exit_code == 1, outcome.output
    assert "boom from the stand-in job" in outcome.output and "log.txt" in outcome.output
    status = cli.invoke(app, ["status", str(results)])
    assert status.exit_code == 0
    assert "2 failed" in status.output and "boom from the stand-in job" in status.output
    assert str(results / "r" / "minco") in status.output
    ok = cli.invoke(app, ["run", str(recipe), "--results", str(results), "--job", f"{JOBS}:counting_job"])
    assert ok.exit_code == 0, ok.output
    assert "2 done, 0 failed" in ok.output


def test_ablate_runs_only_the_missing_variants(write_recipe, tmp_path: Path) -> None:
    results = tmp_path / "results"
    recipe = write_recipe(toy_recipe(seeds=2))
    job = ["--results", str(results), "--job", f"{JOBS}:counting_job"]
    assert cli.invoke(app, ["run", str(recipe), *job]).exit_code == 0
    dry = cli.invoke(app, ["ablate", "--drop", "simsiam,tvd", "--recipe", str(recipe), "--seeds", "1", *job, "--dry-run"])
    assert dry.exit_code == 0, dry.output
    assert "compared with 1 minco run(s), 1 of them done" in dry.output
    assert "2 job(s), 0 already done, 2 to run" in dry.output
    run = cli.invoke(app, ["ablate", "--drop", "tvd", "--recipe", str(recipe), *job])
    assert run.exit_code == 0 and "2 done, 0 failed" in run.output
    assert len(list(results.glob("r/minco-no-tvd/toy_reach/seed*"))) == 2
    again = cli.invoke(app, ["ablate", "--drop", "tvd", "--recipe", str(recipe), *job])
    assert "2 already done, 0 new" in again.output
    bad = cli.invoke(app, ["ablate", "--drop", "lstm", "--recipe", str(recipe)])
    assert bad.exit_code == 2 and "--drop takes one or more of simsiam, tvd, inv" in bad.output
