"""``minco bench runner``: what the runner itself costs, over a queue of equal stand-in jobs.

Each stand-in job sleeps a fixed time (:func:`~minco_cli.runner.standin.sleep_job`) and reports
when it started and ended. Busy fraction = the jobs' own time / (workers x wall time); overhead
per job = the rest of the workers' time / the number of jobs: process start, imports, queue
writes and polling. Goals: overhead under 1 s per job, workers busy at least 95 % of the time.
"""

from __future__ import annotations

import io
import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console

from .api import RunOptions, run_grid
from .expand import expand
from .recipe import Recipe, RecipeSpec

STANDIN_JOB = "minco_cli.runner.standin:sleep_job"
OVERHEAD_GOAL_S = 1.0
BUSY_GOAL = 0.95


@dataclass(frozen=True)
class BenchResult:
    """One measurement of the runner over ``jobs`` stand-in jobs of ``job_seconds`` each."""

    jobs: int
    workers: int
    job_seconds: float
    wall_s: float
    busy_s: float
    failed: int

    @property
    def busy_fraction(self) -> float:
        """Share of the workers' time spent inside jobs."""
        return self.busy_s / (self.workers * self.wall_s)

    @property
    def overhead_per_job_s(self) -> float:
        """Workers' time outside jobs, per job."""
        return (self.workers * self.wall_s - self.busy_s) / self.jobs


def bench_recipe(jobs: int, job_seconds: float, workers: int) -> Recipe:
    """A recipe of ``jobs`` equal stand-in jobs (one per seed) on the toy task."""
    spec = RecipeSpec.model_validate({
        "name": "bench",
        "methods": ["minco"],
        "tasks": ["toy:reach"],
        "seeds": jobs,
        "overrides": {"env.options": {"standin_seconds": job_seconds}},
        "resources": {"workers": workers, "max_attempts": 1},
    })
    return Recipe(path=Path("<bench>"), name="bench", spec=spec)


def bench_runner(jobs: int = 20, job_seconds: float = 2.0, workers: int = 2) -> BenchResult:
    """Run the stand-in queue in a temporary results root and measure it."""
    recipe = bench_recipe(jobs, job_seconds, workers)
    grid = expand(recipe)
    with tempfile.TemporaryDirectory(prefix="minco-bench-") as root:
        options = RunOptions(results=Path(root), job_fn=STANDIN_JOB, live=False)
        quiet = Console(file=io.StringIO())
        started = time.perf_counter()
        result = run_grid(recipe, grid.jobs, options, quiet)
        wall = time.perf_counter() - started
        busy = sum(_job_seconds(Path(root) / job.run_dir) for job in grid.jobs)
    return BenchResult(jobs=jobs, workers=workers, job_seconds=job_seconds, wall_s=wall, busy_s=busy,
                       failed=result.counts["failed"])


def _job_seconds(run_dir: Path) -> float:
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return 0.0
    return float(summary["ended"]) - float(summary["started"])
