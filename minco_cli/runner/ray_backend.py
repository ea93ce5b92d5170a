"""``--backend ray``: the same jobs and results layout, run as Ray tasks (optional ``ray`` package).

The driver (the ``minco run`` process) keeps the queue: it claims jobs, beats their hearts and
records their outcomes, so only one machine ever writes ``queue.sqlite``. Each job is one Ray
task in a fresh worker process (``max_calls=1``) that runs the same
:func:`~minco_cli.runner.execute.execute_job` as a local worker and writes into the run directory
directly: on a cluster the results root must be a path every node sees (a shared file system),
and every node needs this package installed. Without ``--address`` a local Ray is started.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

from .execute import Payload, execute_job
from .local import THREAD_VARIABLES
from .paths import REPO_ROOT
from .queue import Claim, Outcome


@contextmanager
def output_to(log_path: Path) -> Iterator[None]:
    """Send this process's stdout and stderr (file descriptors 1 and 2) to ``log_path``."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with log_path.open("ab") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            for fd, copy in zip((1, 2), saved, strict=True):
                os.dup2(copy, fd)
                os.close(copy)


def run_task(payload_json: str, threads: int) -> str:
    """The Ray task: one attempt of one job; returns the outcome as JSON."""
    payload = Payload.from_json(payload_json)
    os.environ.update(dict.fromkeys(THREAD_VARIABLES, str(threads)))
    run_dir = Path(payload.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    with output_to(run_dir / "log.txt"):
        outcome = execute_job(payload)
    return json.dumps(dataclasses.asdict(outcome))


class RayBackend:
    """Runs claimed jobs as Ray tasks, at most ``workers`` at once."""

    name = "ray"

    def __init__(
        self, workers: int, threads_per_worker: int | None, gpus: Literal["auto", "off"], *, address: str | None = None
    ) -> None:
        import ray  # optional dependency

        self._ray = ray
        self._started_here = not ray.is_initialized()
        if self._started_here:
            # a local Ray gets this checkout on its workers' path; cluster nodes need the package installed
            runtime_env = {"env_vars": {"PYTHONPATH": str(REPO_ROOT)}} if address is None else None
            ray.init(address=address, include_dashboard=False, log_to_driver=False, runtime_env=runtime_env)
        cluster = ray.cluster_resources()
        self.workers = workers
        self.threads = threads_per_worker or max(1, int(cluster.get("CPU", 1)) // workers)
        use_gpu = gpus == "auto" and cluster.get("GPU", 0) >= 1
        self._task = ray.remote(num_cpus=self.threads, num_gpus=1 if use_gpu else 0, max_calls=1, max_retries=0)(
            run_task
        )
        self._running: dict[Any, Claim] = {}
        self._stopping = False

    @property
    def capacity(self) -> int:
        """How many jobs may run at once."""
        return self.workers

    def free_slots(self) -> int:
        """Jobs that may still be started."""
        return 0 if self._stopping else self.workers - len(self._running)

    def active(self) -> int:
        """Jobs still running."""
        return len(self._running)

    def launch(self, claim: Claim, payload: Payload) -> None:
        """Submit the job as a Ray task (its pid is on another worker: None)."""
        self._running[self._task.remote(payload.to_json(), self.threads)] = claim

    def poll(self) -> list[tuple[Claim, Outcome]]:
        """Outcomes of the tasks that ended since the last call."""
        if not self._running:
            return []
        ready, _ = self._ray.wait(list(self._running), num_returns=len(self._running), timeout=0)
        return [(self._running.pop(ref), self._outcome(ref)) for ref in ready]

    def _outcome(self, ref: Any) -> Outcome:
        exceptions = self._ray.exceptions
        try:
            return Outcome(**json.loads(self._ray.get(ref)))
        except exceptions.TaskCancelledError:
            return Outcome("interrupted")
        except exceptions.RayError as error:
            if self._stopping:
                return Outcome("interrupted")
            first_line = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            return Outcome("failed", f"Ray task failed: {type(error).__name__}: {first_line}", retry=True)

    def interrupt(self) -> None:
        """Ask every task to stop (KeyboardInterrupt inside it); no new tasks start."""
        self._stopping = True
        for ref in self._running:
            self._ray.cancel(ref, force=False)

    def kill(self) -> None:
        """Kill every task's worker process now."""
        self._stopping = True
        for ref in self._running:
            self._ray.cancel(ref, force=True)

    def close(self) -> None:
        """Shut down the Ray instance if this backend started it."""
        if self._started_here:
            self._ray.shutdown()
