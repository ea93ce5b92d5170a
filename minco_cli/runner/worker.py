"""Entry point of a local job process: ``python -m minco_cli.runner.worker --outcome-fd N``.

The runner starts it without a shell, writes the :class:`~minco_cli.runner.execute.Payload` as
JSON to its stdin, sends its stdout and stderr to the run's ``log.txt`` and reads the
:class:`~minco_cli.runner.queue.Outcome` back, as JSON, from file descriptor N. No outcome (the
process was killed) tells the runner the attempt crashed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import sys
import threading
import time
from types import FrameType

from .execute import Payload, execute_job


def _interrupt(signum: int, frame: FrameType | None) -> None:
    del signum, frame
    raise KeyboardInterrupt


def _die_with_parent(poll_s: float = 0.5) -> None:
    """Kill this process once its runner is gone, so an orphan never trains beside a retry."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, daemon=True, name="minco-parent-watch").start()


def main(argv: list[str] | None = None) -> int:
    """Run the job on stdin and report its outcome; the exit code is 0 unless the payload is bad."""
    parser = argparse.ArgumentParser(prog="python -m minco_cli.runner.worker")
    parser.add_argument("--outcome-fd", type=int, required=True)
    args = parser.parse_args(argv)
    os.set_inheritable(args.outcome_fd, False)  # the job's own subprocesses must not hold it open
    _die_with_parent()
    # the runner stops a job with SIGINT (Ctrl-C) or SIGTERM: both end it like Ctrl-C would
    signal.signal(signal.SIGTERM, _interrupt)
    payload = Payload.from_json(sys.stdin.read())
    outcome = execute_job(payload)
    with os.fdopen(args.outcome_fd, "w") as channel:
        json.dump(dataclasses.asdict(outcome), channel)
    return 0


if __name__ == "__main__":
    sys.exit(main())
