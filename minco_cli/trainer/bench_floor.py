"""What a gradient step must compute, and how fast this machine can compute it.

:func:`counted_gflop` counts the matmul and convolution work of a call (forward and backward, with
torch's ``FlopCounterMode``); :func:`matmul_gflop_per_second` measures the machine's dense matmul
rate at a dtype and thread count. Their quotient is a step's *floor*: the step's matmul work done at
the best rate this machine's BLAS reaches. An implementation of the same networks at the same batch
cannot run much below it: elementwise work, memory traffic and Python come on top, and the layers'
own shapes rarely reach that rate. ``minco bench trainer`` prints both, so a user sees how much speed
is left to win on their hardware before trying, and how much work each trainer does for a step.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import torch
from torch.utils.flop_counter import FlopCounterMode

from .precision import cpu_has_amx, resolve_precision

# The products grow from the smallest size until one takes long enough to time well; the largest
# sizes are where a BLAS reaches its best rate (a GPU needs more work per call to be measured at all).
_SIZES = {"cpu": (256, 512, 1024, 2048), "cuda": (1024, 2048, 4096, 8192)}
_LONG_ENOUGH_SECONDS = 0.1


def counted_gflop(call: Callable[[], object]) -> float:
    """GFLOP of the matmuls and convolutions that ``call()`` runs, its backward passes included."""
    with FlopCounterMode(display=False) as counter:
        call()
    return counter.get_total_flops() / 1e9


def matmul_gflop_per_second(
    device: torch.device, dtype: torch.dtype = torch.float32, threads: int | None = None, min_seconds: float = 0.3
) -> float:
    """The best rate of square matrix products on ``device`` in ``dtype``, in GFLOP/s.

    On a CPU ``threads`` sets torch's thread count for the measurement (the caller's is restored
    after). The size grows until a product takes long enough to time (so a dtype the hardware lacks,
    bfloat16 on most CPUs, is measured in seconds, not minutes); there the products repeat until
    ``min_seconds`` have passed, at least twice.
    """
    with _torch_threads(threads):
        for size in _SIZES["cuda" if device.type == "cuda" else "cpu"]:
            left = torch.randn(size, size, device=device).to(dtype)
            right = torch.randn(size, size, device=device).to(dtype)
            _product_seconds(left, right)  # warm-up
            if _product_seconds(left, right) >= _LONG_ENOUGH_SECONDS:
                break  # slow enough to time here; a larger size would only take longer
        best, elapsed, repeats = float("inf"), 0.0, 0
        while repeats < 2 or elapsed < min_seconds:
            seconds = _product_seconds(left, right)
            best, elapsed, repeats = min(best, seconds), elapsed + seconds, repeats + 1
    return 2 * size**3 / best / 1e9


def _product_seconds(left: torch.Tensor, right: torch.Tensor) -> float:
    if left.device.type == "cuda":
        torch.cuda.synchronize(left.device)
    start = time.perf_counter()
    torch.mm(left, right)
    if left.device.type == "cuda":
        torch.cuda.synchronize(left.device)
    return time.perf_counter() - start


@contextmanager
def _torch_threads(threads: int | None) -> Iterator[None]:
    """torch's thread count set to ``threads`` (left as it is for None) inside, restored after."""
    previous = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


@dataclass(frozen=True)
class MatmulRates:
    """The machine's matmul rates over a bench (medians of its samples), by each precision's dtype."""

    machine: str
    threads: int
    by_precision: dict[str, float]
    dtype_names: dict[str, str]
    float32: float
    single_thread: float | None  # float32 on one CPU thread, where torch uses more than one
    float32_range: tuple[float, float] = (0.0, 0.0)
    samples: int = 1

    def floor_seconds(self, gflop: float, precision: str) -> float:
        """The least time ``gflop`` of matmul work takes on this machine.

        That is at the faster of ``precision``'s rate and float32's: where bfloat16 is slower than
        float32 (CPUs without bfloat16 hardware), the same step could have run in float32.
        """
        return gflop / max(self.by_precision[precision], self.float32)

    @property
    def summary(self) -> str:
        """The rates in one line: "float32 59.6 GFLOP/s (32.1 - 61.0 over 4 samples) on 2 threads; ..."."""
        low, high = self.float32_range
        parts = [f"float32 {self.float32:.1f} GFLOP/s ({low:.1f} - {high:.1f} over {self.samples} samples)"]
        parts += [f"{self.dtype_names[precision]} {rate:.1f} GFLOP/s" for precision, rate in self.by_precision.items()
                  if self.dtype_names[precision] != "float32"]
        text = ", ".join(parts)
        if self.single_thread is not None:
            text += f" on {self.threads} threads; float32 on 1 thread {self.single_thread:.1f} GFLOP/s"
        return text


class MatmulRateSampler:
    """The machine's matmul rates, sampled between a bench's rounds.

    A shared virtual machine's speed can change twofold within minutes (its two vCPUs may share
    one physical core for a while), so one measurement before or after the timed steps can give a
    floor the steps never had; the median over the rounds is the rate they ran at.
    """

    def __init__(self, device: str, precisions: Iterable[str], threads: int | None = None) -> None:
        self.device = torch.device(device)
        self.dtypes = {precision: resolve_precision(precision, self.device) for precision in precisions}
        self.threads = threads or torch.get_num_threads()  # on a CPU: the threads the timed steps had
        self.single_thread_too = self.device.type == "cpu" and self.threads > 1
        self.measured: dict[torch.dtype | str, list[float]] = {}

    def sample(self) -> None:
        """Measure every dtype once (and float32 on one CPU thread)."""
        for dtype in {torch.float32, *self.dtypes.values()}:
            rate = matmul_gflop_per_second(self.device, dtype, threads=self.threads, min_seconds=0.1)
            self.measured.setdefault(dtype, []).append(rate)
        if self.single_thread_too:
            self.measured.setdefault("single", []).append(matmul_gflop_per_second(self.device, threads=1, min_seconds=0.1))

    def rates(self) -> MatmulRates:
        """The median of the samples taken (one is taken now if none was)."""
        if not self.measured:
            self.sample()
        median = {key: statistics.median(values) for key, values in self.measured.items()}
        if self.device.type == "cuda":
            machine = f"{torch.cuda.get_device_name(self.device)}, torch {torch.__version__}"
        else:
            isa = torch.backends.cpu.get_cpu_capability() + (" + AMX" if cpu_has_amx() else "")
            machine = f"cpu ({isa}), torch {torch.__version__}, {self.threads} thread{'s' if self.threads > 1 else ''}"
        float32 = self.measured[torch.float32]
        return MatmulRates(
            machine=machine,
            threads=self.threads,
            by_precision={precision: median[dtype] for precision, dtype in self.dtypes.items()},
            dtype_names={precision: str(dtype).removeprefix("torch.") for precision, dtype in self.dtypes.items()},
            float32=median[torch.float32],
            single_thread=median.get("single"),
            float32_range=(min(float32), max(float32)),
            samples=len(float32),
        )
