"""``minco bench trainer --against PATH``: the authors' MInCo and this project's presets, side by side.

PATH is a checkout of the authors' repository (github.com/ShiguangSun/minco) that the user keeps
outside this project; nothing of it is copied here. Each contender is a separate worker process
(so its allocator can be chosen at process start) holding one trainer on the same synthetic
replay; the parent asks the workers for one gradient step each in turn, round after round, so
machine noise falls on all of them alike, and reports the median.

Allocators: ``system`` is glibc's malloc as a plain ``python`` gets it; ``glibc-tuned`` raises
glibc's trim and mmap thresholds (``MALLOC_TRIM_THRESHOLD_``, ``MALLOC_MMAP_THRESHOLD_``) so freed
memory is kept for reuse; ``tcmalloc`` preloads gperftools' tcmalloc, which keeps freed pages and
avoids the page faults of re-mapping large tensors. ``minco`` itself runs with tcmalloc where the
library is installed (see :mod:`minco_cli.allocator`).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
import types
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from minco_cli.allocator import allocator_environment

# the authors' README settings for MInCo on distracted DMC (their train.py defaults otherwise)
AUTHORS_MINCO_SETTINGS: dict[str, Any] = {
    "pixel_obs": True, "replay_size": 6000, "embedding_size": 1024, "hidden_size": 200, "belief_size": 200,
    "state_size": 30, "dense_activation_function": "elu", "cnn_activation_function": "relu", "batch_size": 50,
    "chunk_size": 50, "horizon": 15, "gamma": 0.99, "gae_lambda": 0.95, "action_noise": 0.0,
    "action_ent_coef": 3e-4, "latent_ent_coef": 0.0, "free_nats": 3, "model_lr": 3e-4, "actor_lr": 8e-5,
    "value_lr": 8e-5, "grad_clip_norm": 100.0, "disag_model": False, "prior_train_steps": 5, "a": 8e-6,
    "b": 5, "c": 0.015, "cross_inv_dynamics": True, "inv_dynamics_hidden_size": 512, "train_steps": 1,
}
SYNTHETIC_ROWS = 5_000
SYNTHETIC_EPISODE = 500
ACTION_DIM = 6


class BenchError(RuntimeError):
    """The comparison cannot run (a bad checkout, a worker that died); the message says why."""


@dataclass(frozen=True)
class Contender:
    """One trainer in the comparison: whose code, which method and precision, which allocator."""

    code: str  # "authors" or "minco"
    method: str = "minco"
    precision: str = "fp32"
    allocator: str = "system"

    @property
    def name(self) -> str:
        """Whose trainer this is: "authors' MInCo", or this project's preset ("minco preset", "dreamer preset")."""
        return "authors' MInCo" if self.code == "authors" else f"{self.method} preset"

    @property
    def label(self) -> str:
        """The name with the precision (this project's only) and the allocator: "minco preset bf16 [tcmalloc]"."""
        precision = "" if self.code == "authors" else f" {self.precision}"
        return f"{self.name}{precision} [{self.allocator}]"


@dataclass
class ContenderResult:
    contender: Contender
    seconds: list[float] = field(default_factory=list)
    gflop: float | None = None  # the matmul and convolution work of one step, counted on the warm-up

    @property
    def median(self) -> float:
        return statistics.median(self.seconds)


def synthetic_replay(seed: int = 0) -> dict[str, np.ndarray]:
    """Rows of random 64x64 frames, actions and rewards, episodes of ``SYNTHETIC_EPISODE`` steps."""
    rng = np.random.default_rng(seed)
    is_last = np.zeros(SYNTHETIC_ROWS, bool)
    is_last[SYNTHETIC_EPISODE - 1 :: SYNTHETIC_EPISODE] = True
    return {
        "frames": rng.integers(0, 256, (SYNTHETIC_ROWS, 3, 64, 64), dtype=np.uint8),
        "actions": rng.uniform(-1, 1, (SYNTHETIC_ROWS, ACTION_DIM)).astype(np.float32),
        "rewards": rng.uniform(0, 1, SYNTHETIC_ROWS).astype(np.float32),
        "is_last": is_last,
    }


def check_authors_checkout(path: Path) -> None:
    """Raise :class:`BenchError` unless ``path`` looks like the authors' repository."""
    needed = ["minco/minco.py", "common/utils.py", "common/buffers.py", "minco/models/rssm.py"]
    missing = [name for name in needed if not (path / name).is_file()]
    if missing:
        raise BenchError(
            f"{path} is not a checkout of github.com/ShiguangSun/minco (missing {', '.join(missing)}); "
            "clone it somewhere outside this project and pass its path"
        )


# ---- inside a worker process ---------------------------------------------------------------------


def _authors_step(path: Path, threads: int, device: str) -> Callable[[], None]:
    """The authors' MInCo on the synthetic replay; returns one call of ``train_agent`` (1 step)."""
    # their logger imports wandb at module level; it is not on the timed path
    wandb = types.ModuleType("wandb")
    wandb.data_types = types.ModuleType("wandb.data_types")  # type: ignore[attr-defined]
    sys.modules.setdefault("wandb", wandb)
    sys.modules.setdefault("wandb.data_types", wandb.data_types)  # type: ignore[attr-defined]
    sys.path.insert(0, str(path))
    import torch

    torch.set_num_threads(threads)
    from common.utils import set_gpu_mode  # type: ignore[import-not-found]
    from minco.minco import MInCo  # type: ignore[import-not-found]

    set_gpu_mode(device == "cuda")
    config = _AttributeDict(AUTHORS_MINCO_SETTINGS)
    space = types.SimpleNamespace
    env = space(observation_space=space(shape=(3, 64, 64)), action_space=space(shape=(ACTION_DIM,)))
    logger = space(record=lambda *args, **kwargs: None)
    torch.manual_seed(0)
    np.random.seed(0)
    agent = MInCo(config, env, env, logger)
    replay = synthetic_replay()
    for frame, action, reward, done in zip(replay["frames"], replay["actions"], replay["rewards"], replay["is_last"]):
        agent.buffer.push(frame, action, reward, done)
    return agent.train_agent


class _AttributeDict(dict[str, Any]):
    """The attribute access their code reads its config with."""

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None


def _minco_step(method: str, precision: str, threads: int, device: str) -> Callable[[], None]:
    """This project's agent on the same synthetic replay; returns one sampled batch + gradient step."""
    import torch

    from .agent import Agent
    from .presets import resolve_config
    from .replay import SequenceReplay
    from .run import resolve_device

    torch.set_num_threads(threads)
    config = resolve_config(method, "toy:reach", 0, {"precision": precision, "schedule.batch_size": 50, "schedule.sequence_length": 50})
    torch.manual_seed(0)
    torch_device = resolve_device(device)
    agent = Agent(config, ACTION_DIM, torch_device)
    rows = synthetic_replay()
    replay = SequenceReplay(SYNTHETIC_ROWS, (3, 64, 64), ACTION_DIM, "memory")
    for frame, action, reward, last in zip(rows["frames"], rows["actions"], rows["rewards"], rows["is_last"]):
        replay.add(frame, action, float(reward), bool(last))
    rng = np.random.default_rng(0)

    def step() -> None:
        arrays = replay.sample(50, 50, rng)
        agent.train_step(agent.batch_to_device(arrays), agent_step=10_000)
        if torch_device.type == "cuda":
            torch.cuda.synchronize(torch_device)

    return step


def worker_main(spec_json: str) -> None:
    """Build one contender, warm it up, then time one step per ``step`` line read from stdin."""
    spec = json.loads(spec_json)
    contender = Contender(**spec["contender"])
    start = time.perf_counter()
    if contender.code == "authors":
        step = _authors_step(Path(spec["path"]), spec["threads"], spec["device"])
    else:
        step = _minco_step(contender.method, contender.precision, spec["threads"], spec["device"])
    from .bench_floor import counted_gflop

    gflop = counted_gflop(step)  # the warm-up (first-call allocations and kernel selection), its work counted
    print(json.dumps({"ready": time.perf_counter() - start, "gflop": gflop}), flush=True)
    for line in sys.stdin:
        if line.strip() != "step":
            break
        started = time.perf_counter()
        step()
        print(json.dumps({"seconds": time.perf_counter() - started}), flush=True)


# ---- the parent ----------------------------------------------------------------------------------


class _Worker:
    def __init__(self, contender: Contender, spec: dict[str, Any]) -> None:
        self.contender = contender
        env = allocator_environment(contender.allocator, dict(os.environ))
        env["OMP_NUM_THREADS"] = str(spec["threads"])
        env["PYTHONWARNINGS"] = "ignore"  # the authors' code warns about deprecated torch calls on every step
        arguments = [sys.executable, "-m", "minco_cli.trainer.bench_against", json.dumps({**spec, "contender": asdict(contender)})]
        self.process = subprocess.Popen(arguments, stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, text=True)

    def read(self) -> dict[str, Any]:
        assert self.process.stdout is not None
        line = self.process.stdout.readline()
        if not line:
            code = self.process.wait()
            raise BenchError(f"the worker for {self.contender.label} exited with code {code} (its error is printed above)")
        return json.loads(line)

    def step(self) -> float:
        assert self.process.stdin is not None
        self.process.stdin.write("step\n")
        self.process.stdin.flush()
        return float(self.read()["seconds"])

    def close(self) -> None:
        if self.process.stdin is not None:
            self.process.stdin.close()
        try:
            self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.process.kill()


def compare(
    contenders: list[Contender],
    path: Path | None,
    rounds: int = 5,
    threads: int = 2,
    device: str = "cpu",
    on_round: Callable[[int], None] | None = None,
) -> list[ContenderResult]:
    """Time ``rounds`` gradient steps of each contender, interleaved; the start rotates each round."""
    if path is not None:
        check_authors_checkout(path)
    spec = {"path": str(path) if path else None, "threads": threads, "device": device}
    results = [ContenderResult(contender) for contender in contenders]
    workers: list[_Worker] = []
    try:
        # built one at a time so their set-up does not overlap
        for result in results:
            worker = _Worker(result.contender, spec)
            workers.append(worker)
            result.gflop = float(worker.read()["gflop"])  # "ready": built and warmed up
        for round_index in range(rounds):
            for offset in range(len(workers)):
                index = (round_index + offset) % len(workers)
                results[index].seconds.append(workers[index].step())
            if on_round is not None:
                on_round(round_index + 1)
    finally:
        for worker in workers:
            worker.close()
    return results


def default_contenders(methods: list[str], precisions: list[str], allocators: list[str]) -> Iterator[Contender]:
    """The authors' MInCo under each allocator, then each method x precision under each allocator."""
    for allocator in allocators:
        yield Contender("authors", allocator=allocator)
    for method in methods:
        for precision in precisions:
            for allocator in allocators:
                yield Contender("minco", method, precision, allocator)


if __name__ == "__main__":
    worker_main(sys.argv[1])
