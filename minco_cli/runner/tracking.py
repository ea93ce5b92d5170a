"""Metrics beyond the run directory: a CSV export, and optional Weights & Biases.

Metrics always stay local: the trainer's ``metrics.jsonl`` is the record. W&B is optional (the
``wandb`` package is imported only when a recipe asks for it) and only ever reads that file:
``online`` needs ``WANDB_API_KEY`` in the environment and falls back to ``offline`` without it;
runs are grouped by recipe, typed by method and named ``<task>-seed<k>``. Nothing here writes a
credential, or the environment, anywhere.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from minco_cli.atomic import atomic_write

from .expand import Job

METRICS_FILE = "metrics.jsonl"
CSV_FILE = "metrics.csv"


@dataclass(frozen=True)
class TrackingSettings:
    """The recipe's ``logging`` block as the job process needs it."""

    wandb: str = "off"
    project: str = "minco"
    entity: str | None = None
    csv: bool = True
    push_every_s: float = 10.0


def wandb_installed() -> bool:
    """Whether the optional ``wandb`` package can be imported."""
    return importlib.util.find_spec("wandb") is not None


def effective_wandb_mode(requested: str) -> str:
    """``requested``, except that ``online`` without ``WANDB_API_KEY`` becomes ``offline``."""
    if requested == "online" and not os.environ.get("WANDB_API_KEY"):
        return "offline"
    return requested


class MetricsTail:
    """Reads the complete lines appended to ``metrics.jsonl`` since the last read."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.offset = 0

    def new_records(self) -> list[dict[str, Any]]:
        """Records of the complete lines added since the previous call; a partial last line waits."""
        try:
            with self.path.open("rb") as handle:
                handle.seek(self.offset)
                data = handle.read()
        except FileNotFoundError:
            return []
        complete = data[: data.rfind(b"\n") + 1]
        self.offset += len(complete)
        return [json.loads(line) for line in complete.splitlines() if line.strip()]


def read_metrics(path: Path) -> list[dict[str, Any]]:
    """Every complete record of a ``metrics.jsonl`` (a final partial line is ignored)."""
    return MetricsTail(path).new_records()


def export_csv(run_dir: Path) -> Path | None:
    """Write ``metrics.csv`` from ``metrics.jsonl`` (lists as JSON text); None if there are no metrics."""
    records = read_metrics(run_dir / METRICS_FILE)
    if not records:
        return None
    columns = list(dict.fromkeys(key for record in records for key in record))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns, restval="")
    writer.writeheader()
    for record in records:
        writer.writerow({key: json.dumps(value) if isinstance(value, list | dict) else value
                         for key, value in record.items()})
    target = run_dir / CSV_FILE
    atomic_write(target, lambda stream: stream.write(text.getvalue().encode()))
    return target


class WandbSink:
    """One W&B run per job, fed from ``metrics.jsonl``; resumed (same id) when the job is retried."""

    def __init__(self, job: Job, settings: TrackingSettings) -> None:
        import wandb  # optional dependency: only imported when a recipe turns W&B on

        mode = effective_wandb_mode(settings.wandb)
        if mode != settings.wandb:
            print(f"minco: no WANDB_API_KEY set, logging to W&B in {mode} mode", flush=True)
        self.run = wandb.init(
            project=settings.project,
            entity=settings.entity,
            group=job.recipe,
            job_type=job.method,
            name=f"{job.task}-seed{job.seed}",
            id=job.hash[:32],
            resume="allow",
            mode=mode,
            config=job.config,
        )

    def log(self, records: list[dict[str, Any]]) -> None:
        """Send each record's numbers at its ``env_step``, prefixed by its kind (``eval/eval_return``)."""
        for record in records:
            kind = record.get("kind", "metrics")
            values = {f"{kind}/{key}": value for key, value in record.items()
                      if isinstance(value, int | float) and not isinstance(value, bool) and key != "env_step"}
            self.run.log(values, step=int(record.get("env_step", 0)))

    def close(self) -> None:
        """Finish the W&B run."""
        self.run.finish()


@contextmanager
def tracked(job: Job, settings: TrackingSettings, run_dir: Path) -> Iterator[None]:
    """Around a job: stream its metrics to W&B while it runs (if on), export the CSV when it ends."""
    sink = WandbSink(job, settings) if settings.wandb != "off" else None
    stop = threading.Event()
    tail = MetricsTail(run_dir / METRICS_FILE)
    pusher = None
    if sink is not None:
        pusher = threading.Thread(target=_push_until, args=(stop, tail, sink, settings.push_every_s), daemon=True)
        pusher.start()
    try:
        yield
    finally:
        stop.set()
        if pusher is not None and sink is not None:
            pusher.join()
            sink.log(tail.new_records())
            sink.close()
        if settings.csv:
            export_csv(run_dir)


def _push_until(stop: threading.Event, tail: MetricsTail, sink: WandbSink, every_s: float) -> None:
    while not stop.wait(every_s):
        sink.log(tail.new_records())
