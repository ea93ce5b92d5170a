"""A training round's batches, each one gathered while the gradient step before it runs (``replay.prefetch``).

On a GPU a gradient step takes tens of milliseconds and runs asynchronously, so gathering the next
batch from the replay (fancy indexing of uint8 frames, a few to 20 ms at 50 x 50) and copying it to
the device can overlap it. On a CPU the gradient step takes seconds and both cores are busy, so there
is nothing to win (``docs/benchmarks.md``) and ``auto`` leaves it off.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

import torch

Item = TypeVar("Item")


def prefetch_enabled(setting: str, device: torch.device) -> bool:
    """``replay.prefetch``: ``on``, ``off``, or ``auto`` (on for CUDA, off on a CPU)."""
    if setting == "auto":
        return device.type == "cuda"
    return setting == "on"


def round_batches(make: Callable[[], Item], count: int, stop: Callable[[], bool], ahead: bool) -> Generator[Item, None, None]:
    """Up to ``count`` results of ``make()``, in call order, ending early once ``stop()`` is true.

    ``stop`` is asked before each item, as a loop that calls ``make`` itself would ask it. With
    ``ahead``, every call runs in one worker thread, and each call after the first starts while
    the caller still works on the previous item; the calls run one at a time and in the same
    order, so a ``make`` that draws from a random generator draws the same values. The one difference: when ``stop`` ends
    the round after its first item, one call more has been made. Closing the iterator (the
    caller's loop ending, or raising) waits for that call, so nothing touches the replay after
    the round.
    """
    if not ahead:
        for _ in range(count):
            if stop():
                return
            yield make()
        return
    if count < 1 or stop():
        return
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="minco-prefetch") as worker:
        pending = worker.submit(make)
        for index in range(count):
            if index and stop():
                return
            item = pending.result()
            if index + 1 < count:
                pending = worker.submit(make)
            yield item
