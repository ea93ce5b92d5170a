"""Compute estimates for a dry run, from the figures ``minco bench trainer`` last measured here.

``minco bench trainer`` saves its timings to ``$MINCO_CACHE_DIR/bench-trainer.json`` (default
``~/.cache/minco``). A job's estimate is its gradient steps times the measured seconds per step,
scaled by its batch size x sequence length against the measured one, plus its policy actions
times the seconds per action; environment stepping and rendering are not included.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from minco_cli.atomic import atomic_write_json

from .expand import Job

CACHE_FILE = "bench-trainer.json"


def cache_path() -> Path:
    """Where the trainer timings are kept: ``$MINCO_CACHE_DIR`` or ``~/.cache/minco``."""
    root = os.environ.get("MINCO_CACHE_DIR") or Path.home() / ".cache" / "minco"
    return Path(root) / CACHE_FILE


def save_timings(timings: Sequence[Mapping[str, Any]]) -> Path:
    """Keep ``minco bench trainer``'s timings (one mapping per method and precision), newest per
    method, precision and device."""
    path = cache_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    kept = {_timing_key(entry): entry for entry in load_timings()}
    for timing in timings:
        kept[_timing_key(timing)] = {**timing, "measured_at": time.time()}
    atomic_write_json(path, sorted(kept.values(), key=_timing_key))
    return path


def _timing_key(entry: Mapping[str, Any]) -> tuple[str, str, str]:
    # timings saved before precision was recorded were float32
    return entry["device"], entry["method"], entry.get("precision", "fp32")


def _label(method: str, precision: str) -> str:
    """``minco``, or ``minco (bf16)`` at another precision than float32."""
    return method if precision == "fp32" else f"{method} ({precision})"


def load_timings() -> list[dict[str, Any]]:
    """The saved timings, or none when ``minco bench trainer`` never ran here (or its file is unreadable)."""
    try:
        entries = json.loads(cache_path().read_text())
    except (OSError, ValueError):
        return []
    return [entry for entry in entries if isinstance(entry, dict)] if isinstance(entries, list) else []


@dataclass(frozen=True)
class Estimate:
    """Training and acting time of a set of jobs at measured speeds."""

    hours: float
    estimated_jobs: int
    missing_methods: list[str]
    device: str


def planned_gradient_steps(schedule: Mapping[str, Any]) -> int:
    """The gradient steps a run of this ``schedule`` block (a config's, as a mapping) makes in all."""
    rounds = schedule["total_env_steps"] // schedule["train_every_env_steps"]
    return rounds * schedule["train_steps"] + schedule.get("model_warmup_steps", 0)


def job_seconds(job: Job, timing: Mapping[str, Any]) -> float:
    """Seconds of gradient steps and actions ``job`` needs at ``timing``'s measured speed (at most its
    ``schedule.wall_clock_budget_minutes``, after which training stops)."""
    schedule, env = job.config["schedule"], job.config["env"]
    scale = (schedule["batch_size"] * schedule["sequence_length"]) / (timing["batch_size"] * timing["sequence_length"])
    gradient = planned_gradient_steps(schedule) * timing["seconds_per_gradient_step"] * scale
    actions = schedule["total_env_steps"] // env["action_repeat"] * timing["seconds_per_action"]
    budget_minutes = schedule.get("wall_clock_budget_minutes")
    return gradient + actions if budget_minutes is None else min(gradient + actions, budget_minutes * 60)


def estimate(jobs: Sequence[Job], timings: Sequence[Mapping[str, Any]]) -> Estimate | None:
    """The estimate for ``jobs`` on the device most recently timed; None without any timing."""
    if not timings:
        return None
    device = max(timings, key=lambda entry: entry.get("measured_at", 0.0))["device"]
    measured = {_label(*_timing_key(entry)[1:]): entry for entry in timings if entry["device"] == device}
    # a job runs at its config's precision, so only a timing at that precision holds for it
    labels = [_label(job.preset, job.config.get("precision", "fp32")) for job in jobs]
    timed = [(job, measured[label]) for job, label in zip(jobs, labels) if label in measured]
    seconds = sum(job_seconds(job, timing) for job, timing in timed)
    missing = sorted(set(labels) - set(measured))
    return Estimate(hours=seconds / 3600, estimated_jobs=len(timed), missing_methods=missing, device=device)


def estimate_line(jobs: Sequence[Job], workers: int) -> str | None:
    """``compute: about 1,150 hours of training on cpu (575 h with 2 workers) ...``, or None without timings."""
    found = estimate(jobs, load_timings())
    if found is None or not found.estimated_jobs:
        return None
    line = (f"compute: about {found.hours:,.1f} hours of training and acting on {found.device} "
            f"({found.hours / max(workers, 1):,.1f} h with {workers} workers), from `minco bench trainer`; "
            "environment stepping and rendering not included")
    if found.missing_methods:
        line += f"; no timing for {', '.join(found.missing_methods)} ({len(jobs) - found.estimated_jobs} jobs left out)"
    return line
