"""Stand-in jobs with injected faults, run by the runner in real job processes.

The runner imports them by ``module:function`` path (``tests.runner.jobs_standin:<name>``). Each
appends its pid to ``invocations`` in the run directory, so a test can count how often a job
really ran.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

from minco_cli.atomic import atomic_write_json
from minco_cli.runner.standin import sleep_job
from minco_cli.trainer.config import RunConfig

MODULE = "tests.runner.jobs_standin"


def _count(run_dir: Path) -> None:
    with (run_dir / "invocations").open("a") as handle:
        handle.write(f"{os.getpid()}\n")


def invocations(run_dir: Path) -> list[int]:
    """Pids of every process that ran the job in ``run_dir``."""
    path = run_dir / "invocations"
    return [int(line) for line in path.read_text().split()] if path.exists() else []


def counting_job(config: RunConfig, run_dir: Path) -> dict[str, Any]:
    """The package's sleeping stand-in, counted."""
    _count(run_dir)
    return sleep_job(config, run_dir)


def raising_job(config: RunConfig, run_dir: Path) -> None:
    """Always fails with an error that may be transient (retried)."""
    _count(run_dir)
    raise RuntimeError("boom from the stand-in job")


def value_error_job(config: RunConfig, run_dir: Path) -> None:
    """Always fails with a ValueError (deterministic: not retried)."""
    _count(run_dir)
    raise ValueError("loss became NaN at step 3 (stand-in)")


def flaky_job(config: RunConfig, run_dir: Path) -> dict[str, Any]:
    """Fails on its first attempt, succeeds on the next."""
    _count(run_dir)
    if len(invocations(run_dir)) == 1:
        raise RuntimeError("transient failure on the first attempt")
    return sleep_job(config, run_dir)


def no_summary_job(config: RunConfig, run_dir: Path) -> None:
    """Returns without writing summary.json."""
    _count(run_dir)


def checkpointing_job(config: RunConfig, run_dir: Path) -> dict[str, Any]:
    """Six steps, a checkpoint every two; the first attempt SIGKILLs itself mid-checkpoint-write.

    A resume starts from the last complete checkpoint and drops the metrics past it, as the
    trainer does, so a correct retry leaves every step exactly once in ``metrics.jsonl``.
    """
    _count(run_dir)
    checkpoint = run_dir / "checkpoint"
    checkpoint.mkdir(exist_ok=True)
    state = checkpoint / "state.json"
    start = json.loads(state.read_text())["step"] if state.exists() else 0
    metrics = run_dir / "metrics.jsonl"
    kept = [line for line in metrics.read_text().splitlines() if json.loads(line)["env_step"] < start] if metrics.exists() else []
    metrics.write_text("".join(line + "\n" for line in kept))
    for step in range(start, 6):
        with metrics.open("a") as handle:
            handle.write(json.dumps({"kind": "train", "env_step": step, "agent_step": step, "wall_time": 0.0}) + "\n")
        if (step + 1) % 2:
            continue
        if step + 1 == 4 and len(invocations(run_dir)) == 1:
            (checkpoint / "state.json.tmp").write_text('{"ste')  # the write the kill interrupts
            os.kill(os.getpid(), signal.SIGKILL)
        atomic_write_json(state, {"step": step + 1})
    summary = {"status": "done", "env_steps": 6, "final_eval_return": 0.0, "wall_time": 0.0}
    atomic_write_json(run_dir / "summary.json", summary)
    return summary


def slow_job(config: RunConfig, run_dir: Path) -> None:
    """Reports progress, then runs until stopped (two minutes at most); for Ctrl-C and kills."""
    _count(run_dir)
    atomic_write_json(run_dir / "progress.json", {"env_step": 0, "total_env_steps": 1, "last_eval_return": None,
                                                  "wall_time": 0.0})
    time.sleep(120)
