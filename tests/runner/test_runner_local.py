"""The local backend end to end, with injected faults: every case ends with each job's results
exactly once, a clear message and the right exit code."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

from jobs_standin import invocations
from runner_helpers import run_in_process, start_cli, toy_recipe

from minco_cli.runner.api import ExitCode, status_rows
from minco_cli.runner.local import slot_environments
from minco_cli.runner.queue import pid_alive
from minco_cli.runner.tracking import read_metrics

RETRY_TWICE = "resources: {max_attempts: 2}\n"


def _run_dirs(results: Path) -> list[Path]:
    return sorted(path.parent for path in results.glob("*/*/*/seed*/job.json"))


def test_a_grid_runs_once_and_leaves_the_results_layout(write_recipe, tmp_path: Path) -> None:
    recipe = write_recipe(toy_recipe(seeds=2))
    results = tmp_path / "results"
    result = run_in_process(recipe, results, "counting_job")
    assert result.exit_code == ExitCode.OK and result.counts["done"] == 4
    run_dirs = _run_dirs(results)
    assert [path.relative_to(results).parts[:3] for path in run_dirs] == [
        ("r", "dreamer", "toy_reach"), ("r", "dreamer", "toy_reach"), ("r", "minco", "toy_reach"), ("r", "minco", "toy_reach")]
    for run_dir in run_dirs:
        job = json.loads((run_dir / "job.json").read_text())
        assert run_dir.name == f"seed{job['seed']}-{job['hash'][:8]}"
        assert {"recipe", "method", "task", "hash", "git", "packages", "host", "argv", "minco_version"} <= set(job)
        assert "attempt 1" in (run_dir / "log.txt").read_text()
        assert (run_dir / "metrics.csv").read_text().startswith("kind,env_step")
        assert len(invocations(run_dir)) == 1
    again = run_in_process(recipe, results, "counting_job")
    assert again.exit_code == ExitCode.OK and again.enqueued.done and not again.enqueued.new
    assert all(len(invocations(run_dir)) == 1 for run_dir in run_dirs)
    forced = run_in_process(recipe, results, "counting_job", force=True)
    assert forced.exit_code == ExitCode.OK
    assert all(len(invocations(run_dir)) == 1 for run_dir in _run_dirs(results))  # redone from scratch


def test_a_job_that_raises_is_retried_then_failed(write_recipe, tmp_path: Path) -> None:
    results = tmp_path / "results"
    result = run_in_process(write_recipe(toy_recipe(seeds=1, extra=RETRY_TWICE)), results, "raising_job")
    assert result.exit_code == ExitCode.FAILED and result.counts["failed"] == 2
    for row in result.failed:
        assert row.attempts == 2 and row.error == "attempt 2/2: RuntimeError: boom from the stand-in job"
        log = (results / row.run_dir / "log.txt").read_text()
        assert log.count("Traceback") == 2 and "boom from the stand-in job" in log
        assert len(invocations(results / row.run_dir)) == 2


def test_a_value_error_is_not_retried(write_recipe, tmp_path: Path) -> None:
    results = tmp_path / "results"
    result = run_in_process(write_recipe(toy_recipe(seeds=1, extra=RETRY_TWICE)), results, "value_error_job")
    assert result.exit_code == ExitCode.FAILED
    assert [row.attempts for row in result.failed] == [1, 1]
    assert "ValueError: loss became NaN" in result.failed[0].error


def test_a_transient_failure_is_retried_and_succeeds(write_recipe, tmp_path: Path) -> None:
    results = tmp_path / "results"
    result = run_in_process(write_recipe(toy_recipe(seeds=1)), results, "flaky_job")
    assert result.exit_code == ExitCode.OK
    assert [row.attempts for row in status_rows(results)] == [2, 2]


def test_a_job_without_summary_fails_clearly(write_recipe, tmp_path: Path) -> None:
    result = run_in_process(write_recipe(toy_recipe(seeds=1)), tmp_path / "results", "no_summary_job")
    assert result.exit_code == ExitCode.FAILED
    assert "without writing summary.json" in result.failed[0].error


def test_sigkill_during_a_checkpoint_write_resumes_from_the_last_checkpoint(write_recipe, tmp_path: Path) -> None:
    results = tmp_path / "results"
    result = run_in_process(write_recipe(toy_recipe(seeds=1)), results, "checkpointing_job")
    assert result.exit_code == ExitCode.OK
    for row in status_rows(results):
        run_dir = results / row.run_dir
        assert row.state == "done" and row.attempts == 2
        assert [record["env_step"] for record in read_metrics(run_dir / "metrics.jsonl")] == list(range(6))
        first, second = invocations(run_dir)
        assert not pid_alive(first)
        assert json.loads((run_dir / "checkpoint" / "state.json").read_text()) == {"step": 6}


def _wait_for(condition, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.1)


def test_two_runners_at_once_run_each_job_once(write_recipe, tmp_path: Path) -> None:
    recipe = write_recipe(toy_recipe(seeds=4, seconds=0.3))
    results = tmp_path / "results"
    args = ["run", str(recipe), "--results", str(results), "--job", "tests.runner.jobs_standin:counting_job"]
    runners = [start_cli(*args), start_cli(*args)]
    outputs = [runner.communicate(timeout=120)[0] for runner in runners]
    assert [runner.returncode for runner in runners] == [0, 0], outputs
    run_dirs = _run_dirs(results)
    assert len(run_dirs) == 8
    assert all(len(invocations(run_dir)) == 1 for run_dir in run_dirs)
    assert {row.state for row in status_rows(results)} == {"done"}


def test_ctrl_c_stops_cleanly_and_a_later_run_resumes(write_recipe, tmp_path: Path) -> None:
    recipe = write_recipe(toy_recipe(seeds=1))
    results = tmp_path / "results"
    runner = start_cli("run", str(recipe), "--results", str(results), "--job", "tests.runner.jobs_standin:slow_job")
    _wait_for(lambda: len(list(results.glob("r/*/*/*/progress.json"))) == 2)
    runner.send_signal(signal.SIGINT)
    output = runner.communicate(timeout=60)[0]
    assert runner.returncode == ExitCode.INTERRUPTED, output
    assert "run the same command again to resume" in output
    rows = status_rows(results)
    assert [(row.state, row.attempts) for row in rows] == [("queued", 0), ("queued", 0)]
    assert not any(pid_alive(pid) for run_dir in _run_dirs(results) for pid in invocations(run_dir))
    result = run_in_process(recipe, results, "counting_job")
    assert result.exit_code == ExitCode.OK and result.counts["done"] == 2


def test_a_killed_runner_is_taken_over_by_the_next(write_recipe, tmp_path: Path) -> None:
    recipe = write_recipe(toy_recipe(seeds=1))
    results = tmp_path / "results"
    runner = start_cli("run", str(recipe), "--results", str(results), "--job", "tests.runner.jobs_standin:slow_job")
    _wait_for(lambda: len(list(results.glob("r/*/*/*/progress.json"))) == 2)
    os.kill(runner.pid, signal.SIGKILL)
    runner.communicate(timeout=30)
    orphans = [pid for run_dir in _run_dirs(results) for pid in invocations(run_dir)]
    _wait_for(lambda: not any(pid_alive(pid) for pid in orphans), timeout_s=10)  # they die with their runner
    result = run_in_process(recipe, results, "counting_job")
    assert result.exit_code == ExitCode.OK
    assert [(row.state, row.attempts) for row in status_rows(results)] == [("done", 2), ("done", 2)]


def test_cores_and_gpus_are_split_between_workers(monkeypatch) -> None:
    monkeypatch.setattr("minco_cli.runner.local.cpu_count", lambda: 16)
    cpu_slots = slot_environments(2, None, "auto", gpu_ids=[])
    assert [slot["OMP_NUM_THREADS"] for slot in cpu_slots] == ["8", "8"]
    assert [slot["CUDA_VISIBLE_DEVICES"] for slot in cpu_slots] == ["", ""]
    gpu_slots = slot_environments(3, 2, "auto", gpu_ids=["0", "1"])
    assert [slot["CUDA_VISIBLE_DEVICES"] for slot in gpu_slots] == ["0", "1", "0"]
    assert [slot["OMP_NUM_THREADS"] for slot in gpu_slots] == ["2", "2", "2"]
    assert {slot["CUDA_VISIBLE_DEVICES"] for slot in slot_environments(2, None, "off", gpu_ids=["0"])} == {""}


def test_a_gpu_share_packs_jobs_on_each_gpu(monkeypatch) -> None:
    monkeypatch.setattr("minco_cli.runner.local.cpu_count", lambda: 16)
    quarter = slot_environments(10, None, "auto", gpu_ids=["0", "1"], gpus_per_job=0.25)
    assert [slot["CUDA_VISIBLE_DEVICES"] for slot in quarter] == ["0"] * 4 + ["1"] * 4  # 8 slots: what 2 GPUs hold
    assert {slot["OMP_NUM_THREADS"] for slot in quarter} == {"2"}
    assert [slot["CUDA_VISIBLE_DEVICES"] for slot in slot_environments(3, 1, "auto", gpu_ids=["0", "1"],
                                                                        gpus_per_job=0.5)] == ["0", "0", "1"]
    pairs = slot_environments(4, 1, "auto", gpu_ids=["0", "1", "2", "3", "4"], gpus_per_job=2)
    assert [slot["CUDA_VISIBLE_DEVICES"] for slot in pairs] == ["0,1", "2,3"]
    assert [slot["CUDA_VISIBLE_DEVICES"] for slot in slot_environments(2, 1, "auto", gpu_ids=[], gpus_per_job=0.25)] == ["", ""]
