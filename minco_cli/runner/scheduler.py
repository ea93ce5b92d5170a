"""The loop every backend shares: claim jobs into free slots, record how they end, keep beating.

It returns when no job of this runner's wanted set is queued or running anywhere, so two
runners on one results root both return only once the whole set is finished, and a runner
takes over (and retries) the jobs of one that died.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

from .display import ProgressDisplay
from .execute import Payload
from .queue import Claim, JobQueue, Outcome


class Backend(Protocol):
    """Where claimed jobs run: :class:`~minco_cli.runner.local.LocalBackend` or the Ray backend."""

    name: str

    @property
    def capacity(self) -> int: ...

    def free_slots(self) -> int: ...

    def active(self) -> int: ...

    def launch(self, claim: Claim, payload: Payload) -> int | None:
        """Start the job; returns its pid when it runs on this host."""
        ...

    def poll(self) -> list[tuple[Claim, Outcome]]: ...

    def interrupt(self) -> None: ...

    def kill(self) -> None: ...

    def close(self) -> None: ...


def drive(
    queue: JobQueue,
    backend: Backend,
    make_payload: Callable[[Claim], Payload],
    display: ProgressDisplay,
    *,
    poll_s: float = 0.05,
    heartbeat_s: float = 5.0,
    reap_s: float = 2.0,
) -> None:
    """Run the wanted set to the end (KeyboardInterrupt propagates; see :func:`stop`)."""
    last_beat = last_reap = 0.0
    while True:
        record_ended(queue, backend, display)
        now = time.monotonic()
        if now - last_reap > reap_s:
            queue.reap_stale()
            last_reap = now
        while backend.free_slots() > 0 and (claim := queue.claim()) is not None:
            pid = backend.launch(claim, make_payload(claim))
            if pid is not None:
                queue.set_job_pid(claim, pid)
        if now - last_beat > heartbeat_s:
            queue.heartbeat()
            last_beat = now
        counts = queue.wanted_counts()
        display.refresh(counts, queue.rows(wanted_only=True, states=("running",)))
        if backend.active() == 0 and counts["queued"] == 0 and counts["running"] == 0:
            display.refresh(counts, [], force=True)
            return
        time.sleep(poll_s)


def record_ended(queue: JobQueue, backend: Backend, display: ProgressDisplay) -> None:
    """Write the outcome of every job that ended into the queue."""
    for claim, outcome in backend.poll():
        display.finished(claim, queue.finish(claim, outcome), outcome)


def stop(queue: JobQueue, backend: Backend, display: ProgressDisplay, *, grace_s: float = 60.0) -> None:
    """After Ctrl-C: ask running jobs to stop, wait up to ``grace_s`` (a second Ctrl-C kills them).

    Stopped jobs go back to the queue without using an attempt; the next run resumes them.
    """
    if backend.active():
        display.note(f"stopping {backend.active()} running job(s); Ctrl-C again to kill them")
    backend.interrupt()
    deadline = time.monotonic() + grace_s
    try:
        while backend.active() and time.monotonic() < deadline:
            record_ended(queue, backend, display)
            queue.heartbeat()  # still alive: no other runner may take these jobs over meanwhile
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    if backend.active():
        backend.kill()
        while backend.active():
            record_ended(queue, backend, display)
            time.sleep(0.05)
    record_ended(queue, backend, display)
