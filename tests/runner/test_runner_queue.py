"""The SQLite queue: atomic claims across processes, stale runners, attempts, dedup, force."""

from __future__ import annotations

import json
import multiprocessing
import sqlite3
import time
from pathlib import Path

import pytest
from runner_helpers import toy_recipe

from minco_cli.runner.expand import Job, expand
from minco_cli.runner.paths import UnsafePathError
from minco_cli.runner.queue import HOST, QUEUE_FILE, JobQueue, Outcome
from minco_cli.runner.recipe import load_recipe


def _jobs(write_recipe, seeds: int = 4, name: str = "r") -> list[Job]:
    return expand(load_recipe(write_recipe(toy_recipe(name=name, seeds=seeds), name=name))).jobs


def _claim_everything(root: str, specs: list[dict], out: str) -> None:
    queue = JobQueue(Path(root))
    queue.enqueue([Job.from_dict(spec) for spec in specs], max_attempts=1)
    claimed = []
    while (claim := queue.claim()) is not None:
        claimed.append(claim.job.hash)
        claim.run_dir.mkdir(parents=True)  # fails if another process had claimed the job too
        (claim.run_dir / "summary.json").write_text('{"status": "done"}')
        queue.finish(claim, Outcome("done"))
    Path(out).write_text(json.dumps(claimed))


def test_concurrent_claims_never_give_a_job_twice(write_recipe, tmp_path: Path) -> None:
    jobs = _jobs(write_recipe, seeds=30)
    context = multiprocessing.get_context("spawn")
    outputs = [tmp_path / f"claimed{index}.json" for index in range(4)]
    processes = [context.Process(target=_claim_everything, args=(str(tmp_path / "results"),
                                                                 [job.to_dict() for job in jobs], str(out)))
                 for out in outputs]
    for process in processes:
        process.start()
    for process in processes:
        process.join(60)
        assert process.exitcode == 0
    claimed = [job_hash for out in outputs for job_hash in json.loads(out.read_text())]
    assert sorted(claimed) == sorted(job.hash for job in jobs)


def _set_row(root: Path, job_hash: str, **values: object) -> None:
    with sqlite3.connect(root / QUEUE_FILE) as db:
        assignments = ", ".join(f"{key}=?" for key in values)
        db.execute(f"UPDATE jobs SET {assignments} WHERE hash=?", (*values.values(), job_hash))


def test_jobs_of_a_dead_runner_are_taken_back(write_recipe, tmp_path: Path) -> None:
    root = tmp_path / "results"
    job = _jobs(write_recipe, seeds=1)[0]
    queue = JobQueue(root)
    queue.enqueue([job], max_attempts=2)
    claim = queue.claim()
    assert claim is not None and queue.claim() is None
    dead = multiprocessing.get_context("spawn").Process(target=time.sleep, args=(0,))
    dead.start()
    dead.join()
    _set_row(root, job.hash, owner_pid=dead.pid, job_pid=dead.pid)
    assert queue.reap_stale() == [job.hash]
    retry = queue.claim()
    assert retry is not None and retry.attempt == 2
    assert queue.finish(claim, Outcome("done")) == "lost"  # the old attempt can no longer report
    _set_row(root, job.hash, owner_host="elsewhere", heartbeat=time.time() - 3600)
    assert queue.reap_stale() == [job.hash]
    (row,) = queue.rows()
    assert row.state == "failed" and "no heartbeat from elsewhere" in row.error and row.attempts == 2


def test_a_live_runner_keeps_its_jobs(write_recipe, tmp_path: Path) -> None:
    root = tmp_path / "results"
    job = _jobs(write_recipe, seeds=1)[0]
    mine, other = JobQueue(root), JobQueue(root)
    mine.enqueue([job], max_attempts=2)
    assert mine.claim() is not None
    other.owner_pid += 1  # another runner on this host, alive: it must not take the job
    _set_row(root, job.hash, owner_pid=mine.owner_pid, owner_host=HOST)
    assert other.reap_stale() == []


def test_attempts_interrupts_and_retries(write_recipe, tmp_path: Path) -> None:
    queue = JobQueue(tmp_path / "results")
    job = _jobs(write_recipe, seeds=1)[0]
    queue.enqueue([job], max_attempts=2)
    claim = queue.claim()
    assert queue.finish(claim, Outcome("interrupted")) == "queued"
    claim = queue.claim()
    assert claim.attempt == 1  # an interrupted attempt does not count
    assert queue.finish(claim, Outcome("failed", "oom", retry=True)) == "queued"
    claim = queue.claim()
    assert claim.attempt == 2
    assert queue.finish(claim, Outcome("failed", "oom again", retry=True)) == "failed"
    assert queue.rows()[0].error == "attempt 2/2: oom again"
    queue.enqueue([job], max_attempts=2)  # a new run gives a failed job fresh attempts
    assert queue.claim().attempt == 1


def test_done_under_any_recipe_force_and_lost_results(write_recipe, tmp_path: Path) -> None:
    root = tmp_path / "results"
    first, second = _jobs(write_recipe, name="first")[0], _jobs(write_recipe, name="second")[0]
    assert first.hash == second.hash and first.run_dir != second.run_dir
    queue = JobQueue(root)
    queue.enqueue([first], max_attempts=1)
    claim = queue.claim()
    claim.run_dir.mkdir(parents=True)
    (claim.run_dir / "summary.json").write_text('{"status": "done"}')
    queue.finish(claim, Outcome("done"))
    assert queue.enqueue([second], max_attempts=1).done == [second.hash]
    assert queue.claim() is None
    forced = queue.enqueue([second], max_attempts=1, force=True)
    assert forced.requeued == [second.hash]
    assert queue.claim().run_dir == root / second.run_dir
    assert (root / first.run_dir / "summary.json").exists()  # another recipe's results are left alone


def test_a_lost_queue_is_rebuilt_from_finished_run_directories(write_recipe, tmp_path: Path) -> None:
    root = tmp_path / "results"
    job = _jobs(write_recipe, seeds=1)[0]
    (root / job.run_dir).mkdir(parents=True)
    (root / job.run_dir / "summary.json").write_text('{"status": "done"}')
    assert JobQueue(root).enqueue([job], max_attempts=1).done == [job.hash]


def test_a_done_job_whose_results_vanished_runs_again(write_recipe, tmp_path: Path) -> None:
    queue = JobQueue(tmp_path / "results")
    job = _jobs(write_recipe, seeds=1)[0]
    queue.enqueue([job], max_attempts=1)
    queue.finish(queue.claim(), Outcome("done"))  # no summary.json on disk
    assert queue.enqueue([job], max_attempts=1).requeued == [job.hash]


def test_run_directories_stay_inside_the_root(write_recipe, tmp_path: Path) -> None:
    job = _jobs(write_recipe, seeds=1)[0]
    evil = Job.from_dict({**job.to_dict(), "run_dir": "../../outside"})
    with pytest.raises(UnsafePathError):
        JobQueue(tmp_path / "results").enqueue([evil], max_attempts=1)
    assert not (tmp_path.parent / "outside").exists()
