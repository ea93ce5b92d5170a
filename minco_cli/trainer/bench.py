"""``minco bench trainer``: seconds per gradient step and per action, per method and precision, side by side.

Every method (at every precision asked for) is timed in the same process on the same random batch, so the ratios are
comparable even on a noisy machine; the projected hours assume the paper's schedule (100 gradient
steps per 1,000 environment steps) and leave out environment stepping and rendering, which
``minco bench envs`` measures.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from .agent import Agent
from .presets import resolve_config
from .run import resolve_device


@dataclass(frozen=True)
class TrainerTiming:
    method: str
    batch_size: int
    sequence_length: int
    seconds_per_gradient_step: float
    seconds_per_action: float
    device: str
    precision: str = "fp32"

    def hours_per_million_env_steps(self, gradient_steps_per_1000_env_steps: int = 100, action_repeat: int = 2) -> float:
        """Training and acting time of a 1M-environment-step run at this speed."""
        gradient_steps = 1_000 * gradient_steps_per_1000_env_steps
        actions = 1_000_000 // action_repeat
        return (gradient_steps * self.seconds_per_gradient_step + actions * self.seconds_per_action) / 3600


def time_trainer(
    methods: list[str],
    batch_size: int = 50,
    sequence_length: int = 50,
    steps: int = 3,
    device: str = "auto",
    action_dim: int = 6,
    precisions: Sequence[str] = ("fp32",),
) -> list[TrainerTiming]:
    """Time ``steps`` gradient steps (after one warm-up) and 50 actions of each method at each precision."""
    torch_device = resolve_device(device)
    rng = np.random.default_rng(0)
    arrays: dict[str, np.ndarray] = {
        "frames": rng.integers(0, 256, (sequence_length, batch_size, 3, 64, 64), dtype=np.uint8),
        "actions": rng.uniform(-1, 1, (sequence_length, batch_size, action_dim)).astype(np.float32),
        "rewards": rng.uniform(0, 1, (sequence_length, batch_size)).astype(np.float32),
        "is_last": np.zeros((sequence_length, batch_size), np.float32),
    }
    timings = []
    for method, precision in itertools.product(methods, precisions):
        config = resolve_config(
            method, "toy:reach", 0, {"precision": precision, "schedule.batch_size": batch_size, "schedule.sequence_length": sequence_length}
        )
        torch.manual_seed(0)
        agent = Agent(config, action_dim, torch_device)
        batch = agent.batch_to_device(arrays)
        agent.train_step(batch, agent_step=0)
        _synchronise(torch_device)
        start = time.perf_counter()
        for _ in range(steps):
            agent.train_step(batch, agent_step=0)
        _synchronise(torch_device)
        per_step = (time.perf_counter() - start) / steps
        policy_state = agent.initial_policy_state()
        frame = arrays["frames"][0, 0]
        start = time.perf_counter()
        for _ in range(50):
            _, policy_state = agent.act(frame, policy_state, explore=True)
        _synchronise(torch_device)
        per_action = (time.perf_counter() - start) / 50
        timings.append(TrainerTiming(method, batch_size, sequence_length, per_step, per_action, str(torch_device), precision))
    return timings


def _synchronise(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
