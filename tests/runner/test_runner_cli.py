"""The commands as a user sees them: output, messages and exit codes 0 / 1 / 2."""

from __future__ import annotations

import sqlite3
import time
from contextlib import closing
from pathlib import Path
from typing import Any

import pytest
from cli_app import app
from runner_helpers import JOBS, toy_recipe
from typer.testing import CliRunner

from minco_cli.runner.api import plan
from minco_cli.runner.estimate import estimate, job_seconds, save_timings
from minco_cli.runner.expand import Job
from minco_cli.runner.overrides import parse_selection

cli = CliRunner(env={"COLUMNS": "400"})  # no wrapping of long messages and paths


def test_dry_run_prints_the_table_and_count_and_writes_nothing(write_recipe, tmp_path: Path) -> None:
    results = tmp_path / "results"
    outcome = cli.invoke(app, ["run", str(write_recipe(toy_recipe(seeds=3))), "--results", str(results), "--dry-run"])
    assert outcome.exit_code == 0, outcome.output
    assert "2 methods x 1 task x 3 seeds = 6 jobs, 6 new" in outcome.output and "dreamer" in outcome.output
    assert not results.exists()


def test_dry_run_table_fits_80_columns_with_swept_values_as_columns(write_recipe, tmp_path: Path) -> None:
    recipe = write_recipe("""
        methods: [minco, repo]
        tasks: [dmc:cartpole-swingup, dmc:walker-walk]
        seeds: 2
        axes: {kl.c: [0.01, 0.1]}
        toggles: [simsiam]
        """)
    outcome = CliRunner(env={"COLUMNS": "80"}).invoke(app, ["run", str(recipe), "--results", str(tmp_path), "--dry-run",
                                                            "--limit", "0"])
    assert outcome.exit_code == 0, outcome.output
    lines = outcome.output.splitlines()
    assert max(map(len, lines)) <= 80
    header = next(line for line in lines if line.lstrip().startswith("#"))
    assert header.split() == ["#", "method", "task", "seed", "kl.c", "hash", "state"]
    assert any(line.split()[1:5] == ["minco-no-simsiam", "cartpole-swingup", "1", "0.1"] for line in lines[2:26])
    assert "4 methods x 2 tasks x 2 seeds x 2 kl.c = 32 jobs, 32 new" in outcome.output


def test_set_and_filters_narrow_the_grid_and_enter_the_hash(write_recipe, tmp_path: Path) -> None:
    recipe = write_recipe(toy_recipe(seeds=3))
    narrowed = cli.invoke(app, ["run", str(recipe), "--results", str(tmp_path), "--dry-run",
                                "--methods", "dreamer", "--tasks", "reach", "--seeds", "1,7"])
    assert narrowed.exit_code == 0, narrowed.output
    assert "1 method x 1 task x 2 seeds = 2 jobs, 2 new" in narrowed.output
    full = {(job.method, job.seed): job.hash for job in plan(recipe)[1].jobs}
    selected = plan(recipe, parse_selection([], methods=["dreamer"], tasks=["reach"], seeds=["1,7"]))[1].jobs
    assert [(job.method, job.task, job.seed) for job in selected] == [("dreamer", "toy:reach", 1), ("dreamer", "toy:reach", 7)]
    assert selected[0].hash == full[("dreamer", 1)]
    ranged = plan(recipe, parse_selection([], methods=["dreamer"], seeds=["2-4", "0,3"]))[1].jobs
    assert [job.seed for job in ranged] == [2, 3, 4, 0]  # a range is inclusive; a seed given twice runs once
    assert [job.hash for job in ranged][:1] == [full[("dreamer", 2)]]
    changed = plan(recipe, parse_selection(["kl.c=0.5"], seeds=["0"]))[1].jobs
    assert [job.config["kl"]["c"] for job in changed] == [0.5, 0.5]
    assert all(job.hash != full[(job.method, job.seed)] for job in changed)


def test_set_is_above_every_recipe_setting(write_recipe) -> None:
    recipe = write_recipe(toy_recipe(seeds=1, extra="""
        overrides_placeholder: null
        """).replace("overrides_placeholder: null\n", "axes: {kl.c: [0.01, 0.1]}\n"))
    loaded, grid = plan(recipe, parse_selection(["kl.c=8e-1", "schedule.batch_size=8"], methods=["minco"]))
    assert [job.config["kl"]["c"] for job in grid.jobs] == [0.8]
    assert grid.duplicates == 1 and grid.jobs[0].config["schedule"]["batch_size"] == 8
    assert loaded.command_line == {"kl.c": 0.8, "schedule.batch_size": 8}


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--set", "kl.aa=1"], "error: --set kl.aa=1: unknown setting 'kl.aa'; did you mean kl.a"),
        (["--set", "a=1"], "error: --set a=1: unknown setting 'a'; did you mean kl.a?"),
        (["--set", "videos.train=clips"], "error: --set videos.train=clips: unknown setting 'videos.train'; a recipe's "
                                          "videos: block writes the setting env.videos, which --set takes as env.videos=VALUE"),
        (["--set", "videos.eval=clips"], "error: --set videos.eval=clips: unknown setting 'videos.eval'; a recipe's "
                                         "videos: block writes the setting env.eval_videos"),
        (["--set", "budget.batch_size=8"], "error: --set budget.batch_size=8: unknown setting 'budget.batch_size'; "
                                           "a recipe's budget: block writes the setting schedule.batch_size"),
        (["--set", "overrides.kl.a=1"], "error: --set overrides.kl.a=1: unknown setting 'overrides.kl.a'; "
                                        "a recipe's overrides: block writes the setting kl.a"),
        (["--set", "budget.batch_sise=8"], "error: --set budget.batch_sise=8: unknown setting 'budget.batch_sise'; did you mean"),
        (["--set", "kl.a"], "error: --set expects KEY=VALUE, got 'kl.a'"),
        (["--set", "kl.a=abc"], "error: --set kl.a=abc: Input should be a valid number"),
        (["--set", "seed=3"], "error: --set seed: set by --seeds, not by --set"),
        (["--tasks", "rech"], "error: --tasks rech: unknown task; did you mean toy:reach?"),
        (["--methods", "minko"], "error: --methods minko: not a method of recipe r; did you mean minco?"),
        (["--seeds", "one"], "error: --seeds takes integers or ranges such as 0-4, got 'one'"),
        (["--seeds", "-2"], "error: --seeds: -2 is negative"),
        (["--seeds", "4-1"], "error: --seeds 4-1: the range ends before it starts"),
        (["--seeds", "0-99999999"], "error: --seeds 0-99999999: more than 10,000 seeds"),
        (["--seeds", "2147483648"], "error: --seeds 2147483648: a seed must be at most 2147483647"),
    ],
)
def test_command_line_mistakes_are_reported_as_such(write_recipe, tmp_path: Path, options: list[str], message: str) -> None:
    outcome = cli.invoke(app, ["run", str(write_recipe(toy_recipe())), "--results", str(tmp_path), "--dry-run", *options])
    assert outcome.exit_code == 2
    assert outcome.output.startswith(message), outcome.output
    assert "r.yaml" not in outcome.output


def test_ambiguous_short_task_names_are_refused(write_recipe, tmp_path: Path) -> None:
    recipe = write_recipe("methods: [minco]\ntasks: [dmc:walker-walk, dmc_distracted:walker-walk]\n"
                          "videos: {train: tests/envs/data}\n")
    outcome = cli.invoke(app, ["run", str(recipe), "--dry-run", "--tasks", "walker-walk"])
    assert outcome.exit_code == 2
    assert "--tasks walker-walk: ambiguous, it is the short name of dmc:walker-walk, dmc_distracted:walker-walk" in outcome.output


def test_a_missing_video_folder_given_with_set_is_a_command_line_mistake(write_recipe, tmp_path: Path) -> None:
    outcome = cli.invoke(app, ["run", str(write_recipe(toy_recipe())), "--results", str(tmp_path / "results"),
                               "--set", f"env.videos={tmp_path / 'clips'}"])
    assert outcome.exit_code == 2
    assert outcome.output.startswith(f"error: --set env.videos={tmp_path / 'clips'}: no videos at {tmp_path / 'clips'}")


def test_bad_input_exits_2_with_the_message(write_recipe, tmp_path: Path) -> None:
    outcome = cli.invoke(app, ["run", str(write_recipe("methods: [minko]\ntasks: [toy:reach]\n"))])
    assert outcome.exit_code == 2
    assert "methods[0].preset" in outcome.output and "minco" in outcome.output
    assert cli.invoke(app, ["run", str(tmp_path / "missing.yaml")]).exit_code == 2
    assert cli.invoke(app, ["run", "quickstart", "--backend", "slurrm"]).exit_code == 2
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
    assert status.exit_code == 1
    assert "2 failed" in status.output and "boom from the stand-in job" in status.output
    assert str(results / "r" / "minco") in status.output
    ok = cli.invoke(app, ["run", str(recipe), "--results", str(results), "--job", f"{JOBS}:counting_job"])
    assert ok.exit_code == 0, ok.output
    assert "2 done, 0 failed" in ok.output
    assert cli.invoke(app, ["status", str(results)]).exit_code == 0


def test_a_failed_job_names_its_whole_log_path_on_a_narrow_console(write_recipe, tmp_path: Path) -> None:
    results = tmp_path / ("results-" + "x" * 80)  # the log's path is far wider than 80 columns
    recipe = write_recipe(toy_recipe(seeds=1, extra="resources: {max_attempts: 1}\n"))
    outcome = CliRunner(env={"COLUMNS": "80"}).invoke(app, ["run", str(recipe), "--results", str(results), "--job", f"{JOBS}:raising_job"])
    assert outcome.exit_code == 1, outcome.output
    logs = [line.split("log: ", 1)[1] for line in outcome.output.splitlines() if "log: " in line]
    assert len(logs) == 2 and all(Path(log).is_file() and Path(log).name == "log.txt" for log in logs), outcome.output


def test_status_shows_swept_values_progress_and_stale_jobs(write_recipe, tmp_path: Path) -> None:
    results = tmp_path / "results"
    recipe = write_recipe(toy_recipe(seeds=1).replace("methods: [minco, dreamer]", "methods: [minco]")
                          + "axes: {kl.c: [0.01, 0.1]}\n")
    assert cli.invoke(app, ["run", str(recipe), "--results", str(results), "--job", f"{JOBS}:counting_job"]).exit_code == 0
    with closing(sqlite3.connect(results / "queue.sqlite")) as db, db:
        # the second job as a runner on another host left it: running, last heartbeat ten minutes ago
        db.execute("UPDATE jobs SET state='running', owner_host='gone-host', owner_pid=1, heartbeat=?, started=? "
                   "WHERE seq=(SELECT MAX(seq) FROM jobs)", (time.time() - 600, time.time() - 700))
    outcome = cli.invoke(app, ["status", str(results)])
    assert outcome.exit_code == 0, outcome.output
    rows = [line.split() for line in outcome.output.splitlines()]
    header = next(row for row in rows if row[:1] == ["state"])
    assert header == ["state", "recipe", "method", "task", "seed", "swept", "env", "step", "last", "eval", "elapsed", "tries"]
    done = next(row for row in rows if row[:1] == ["done"])
    assert done[1:7] == ["r", "minco", "reach", "0", "kl.c=0.01", "1,000,000/1,000,000"]
    stale = next(row for row in rows if row[:1] == ["stale"] and len(row) > 8)
    assert stale[5] == "kl.c=0.1" and stale[-2] == "11m40s"
    assert "1 done, 0 failed, 0 running, 1 stale, 0 queued" in outcome.output
    assert "no heartbeat from gone-host for over 60 s; `minco run` takes it over" in outcome.output


def test_ablate_runs_only_the_missing_variants(write_recipe, tmp_path: Path) -> None:
    results = tmp_path / "results"
    recipe = write_recipe(toy_recipe(seeds=2))
    job = ["--results", str(results), "--job", f"{JOBS}:counting_job"]
    assert cli.invoke(app, ["run", str(recipe), *job]).exit_code == 0
    dry = cli.invoke(app, ["ablate", "--drop", "simsiam,tvd", "--recipe", str(recipe), "--seeds", "1", *job, "--dry-run"])
    assert dry.exit_code == 0, dry.output
    assert "compared with 1 minco run(s), 1 of them done" in dry.output
    assert "2 methods x 1 task x 1 seed = 2 jobs, 2 new" in dry.output
    run = cli.invoke(app, ["ablate", "--drop", "tvd", "--recipe", str(recipe), *job])
    assert run.exit_code == 0 and "2 done, 0 failed" in run.output
    assert len(list(results.glob("r/minco-no-tvd/toy_reach/seed*"))) == 2
    again = cli.invoke(app, ["ablate", "--drop", "tvd", "--recipe", str(recipe), *job])
    assert "2 already done, 0 new" in again.output
    bad = cli.invoke(app, ["ablate", "--drop", "lstm", "--recipe", str(recipe)])
    assert bad.exit_code == 2 and bad.output.startswith("error: --drop lstm: not a component; --drop (and --add) take "
                                                        "one or more of simsiam, tvd, inv")
    assert str(recipe) not in bad.output  # the mistake is on the command line, not in the recipe


def test_ablate_does_not_add_a_component_the_base_lacks(write_recipe, tmp_path: Path) -> None:
    recipe = str(write_recipe(toy_recipe(seeds=1)))
    dropped = cli.invoke(app, ["ablate", "--drop", "tvd", "--base", "dreamer", "--recipe", recipe, "--dry-run"])
    assert dropped.exit_code == 2
    assert ("error: --drop tvd: dreamer has no tvd to drop; dreamer-tvd, which adds it, is a transfer: --add tvd"
            in dropped.output)
    added = cli.invoke(app, ["ablate", "--add", "tvd", "--base", "dreamer", "--recipe", recipe, "--dry-run",
                             "--results", str(tmp_path)])
    assert added.exit_code == 0, added.output
    assert "1 method x 1 task x 1 seed = 1 job, 1 new" in added.output and "dreamer-tvd" in added.output
    wrong_way = cli.invoke(app, ["ablate", "--add", "tvd", "--recipe", recipe, "--dry-run"])
    assert wrong_way.exit_code == 2 and "--add tvd: minco already has tvd" in wrong_way.output


def test_dry_run_estimates_compute_from_saved_bench_timings(write_recipe, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("MINCO_CACHE_DIR", str(tmp_path / "cache"))
    recipe = write_recipe(toy_recipe(seeds=2, extra="budget: {total_env_steps: 10000, train_every_env_steps: 1000}\n"))
    dry = ["run", str(recipe), "--results", str(tmp_path / "results"), "--dry-run", "--workers", "2"]
    assert "compute:" not in cli.invoke(app, dry).output
    measured = {"batch_size": 50, "sequence_length": 50, "seconds_per_gradient_step": 2.0, "seconds_per_action": 0.01,
                "device": "cpu"}
    save_timings([{"method": "minco", **measured}])
    outcome = cli.invoke(app, dry)
    assert outcome.exit_code == 0, outcome.output
    # per minco job: 10 rounds x 100 steps x 2 s + 5,000 actions x 0.01 s = 2,050 s; two seeds
    assert ("compute: about 1.1 hours of training and acting on cpu (0.6 h with 2 workers), from `minco bench trainer`; "
            "environment stepping and rendering not included; no timing for dreamer (2 jobs left out)") in outcome.output


def test_backend_mistakes_are_command_line_errors(write_recipe, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # no sbatch, no srun
    recipe = str(write_recipe(toy_recipe()))
    slurm = cli.invoke(app, ["run", recipe, "--results", str(tmp_path), "--backend", "slurm"])
    assert slurm.exit_code == 2
    assert slurm.output.startswith("error: --backend slurm: no sbatch or srun on PATH; run from a Slurm login node")
    share = cli.invoke(app, ["run", recipe, "--results", str(tmp_path), "--gpus-per-job", "1.5"])
    assert share.exit_code == 2 and "--gpus-per-job takes a share of one GPU (<= 1) or whole GPUs, got 1.5" in share.output
    assert not (tmp_path / "queue.sqlite").exists()


# 10 rounds of 100 gradient steps at 2 s each, acting free
ESTIMATE_TIMING = {"batch_size": 50, "sequence_length": 50, "seconds_per_gradient_step": 2.0, "seconds_per_action": 0.0}
ESTIMATE_SCHEDULE = {"total_env_steps": 10_000, "train_every_env_steps": 1000, "train_steps": 100, "batch_size": 50, "sequence_length": 50}


def estimate_job(schedule: dict[str, Any]) -> Job:
    """A job whose config holds only what ``job_seconds`` reads."""
    config = {"schedule": schedule, "env": {"action_repeat": 2}}
    return Job(recipe="r", method="minco", preset="minco", task="toy:reach", seed=0, variables={}, config=config, hash="0" * 64, run_dir="r")


def test_the_estimate_counts_model_warmup_steps() -> None:
    timing, schedule = ESTIMATE_TIMING, ESTIMATE_SCHEDULE
    job = estimate_job(dict(schedule))
    assert job_seconds(job, timing) == 10 * 100 * 2.0
    job.config["schedule"] = {**schedule, "model_warmup_steps": 300}
    assert job_seconds(job, timing) == (10 * 100 + 300) * 2.0


def test_the_estimate_takes_the_timing_at_the_jobs_precision() -> None:
    fp32_job, bf16_job = estimate_job(dict(ESTIMATE_SCHEDULE)), estimate_job(dict(ESTIMATE_SCHEDULE))
    bf16_job.config["precision"] = "bf16"
    fp32 = {"method": "minco", "device": "cpu", **ESTIMATE_TIMING}  # saved before precision was recorded
    bf16 = {**fp32, "precision": "bf16", "seconds_per_gradient_step": 0.5}
    both = estimate([fp32_job, bf16_job], [fp32, bf16])
    assert both is not None and both.missing_methods == []
    assert both.hours * 3600 == pytest.approx(10 * 100 * 2.0 + 10 * 100 * 0.5)
    fp32_only = estimate([fp32_job, bf16_job], [fp32])
    assert fp32_only is not None and fp32_only.estimated_jobs == 1 and fp32_only.missing_methods == ["minco (bf16)"]


def test_the_estimate_of_a_job_with_a_wall_clock_budget_is_at_most_the_budget() -> None:
    timing, schedule = ESTIMATE_TIMING, ESTIMATE_SCHEDULE
    job = estimate_job({**schedule, "wall_clock_budget_minutes": 10})
    assert job_seconds(job, timing) == 10 * 60
    job.config["schedule"]["wall_clock_budget_minutes"] = 60
    assert job_seconds(job, timing) == 10 * 100 * 2.0
