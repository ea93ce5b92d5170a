"""Helpers of the runner tests: stand-in recipes, quiet in-process runs, the CLI as a process."""

from __future__ import annotations

import io
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

from rich.console import Console

from minco_cli.runner.api import RunOptions, RunResult, plan, run_grid
from minco_cli.runner.paths import REPO_ROOT

JOBS = "tests.runner.jobs_standin"
CLI_APP = Path(__file__).with_name("cli_app.py")


def toy_recipe(name: str = "r", seeds: int = 2, seconds: float = 0.05, extra: str = "") -> str:
    """A stand-in recipe: minco and dreamer on the toy task."""
    return textwrap.dedent(f"""
        name: {name}
        methods: [minco, dreamer]
        tasks: [toy:reach]
        seeds: {seeds}
        overrides:
          env.options: {{standin_seconds: {seconds}}}
        """).lstrip() + textwrap.dedent(extra)


def run_in_process(recipe: Path, results: Path, job: str, **options: object) -> RunResult:
    """Plan and run a recipe in this process with the stand-in ``job`` (a name in jobs_standin)."""
    loaded, grid = plan(recipe)
    run_options = RunOptions(results=results, job_fn=f"{JOBS}:{job}", live=False, **options)  # type: ignore[arg-type]
    return run_grid(loaded, grid.jobs, run_options, Console(file=io.StringIO()))


def start_cli(*args: str) -> subprocess.Popen[str]:
    """The runner's commands in a separate process (``python tests/runner/cli_app.py ...``), with
    SIGINT at its default: a shell without job control starts background commands (``make test &``)
    with SIGINT ignored, which the process would inherit, and the Ctrl-C tests would then fail."""
    return subprocess.Popen([sys.executable, str(CLI_APP), *args], cwd=REPO_ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
