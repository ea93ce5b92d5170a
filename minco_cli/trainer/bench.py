"""``minco bench trainer``: seconds per gradient step and per action, per method and precision, side by side.

Every method (at every precision asked for) is timed in the same process on the same random batch,
taking turns one gradient step at a time, so the ratios are comparable even on a noisy machine; the
projected hours assume the paper's schedule (100 gradient steps per 1,000 environment steps) and
leave out environment stepping and rendering, which ``minco bench envs`` measures. The warm-up
step of each agent is the one whose matmul and convolution work is counted (:mod:`.bench_floor`), so
counting costs no extra step and touches no timed one.
"""

from __future__ import annotations

import functools
import itertools
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from .agent import Agent
from .bench_floor import counted_gflop
from .presets import resolve_config
from .run import resolve_device
from .world_model import Batch


@dataclass(frozen=True)
class TrainerTiming:
    method: str
    batch_size: int
    sequence_length: int
    seconds_per_gradient_step: float
    seconds_per_action: float
    device: str
    gflop_per_gradient_step: float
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
    on_round: Callable[[], None] | None = None,
) -> list[TrainerTiming]:
    """Time ``steps`` gradient steps and 50 actions of each method at each precision, taking turns.

    Every agent is built and makes one warm-up step first, whose GFLOP are counted; then each round
    gives every agent one gradient step in turn (and, after the training rounds, ten actions each for
    five rounds), so a change in the machine's speed falls on all of them alike. Each figure is the
    median over rounds. ``on_round`` is called after each round of gradient steps (``minco bench
    trainer`` samples the machine's matmul rate there).
    """
    torch_device = resolve_device(device)
    arrays = random_batch_arrays(sequence_length, batch_size, action_dim)
    agents: dict[tuple[str, str], tuple[Agent, Batch]] = {}
    gflop: dict[tuple[str, str], float] = {}
    for method, precision in itertools.product(methods, precisions):
        config = resolve_config(
            method, "toy:reach", 0, {"precision": precision, "schedule.batch_size": batch_size, "schedule.sequence_length": sequence_length}
        )
        torch.manual_seed(0)
        agent = Agent(config, action_dim, torch_device)
        batch = agent.batch_to_device(arrays)
        gflop[(method, precision)] = counted_gflop(functools.partial(agent.train_step, batch, agent_step=0))  # the warm-up
        agents[(method, precision)] = (agent, batch)
    step_seconds: dict[tuple[str, str], list[float]] = {key: [] for key in agents}
    for _ in range(steps):
        for key, (agent, batch) in agents.items():
            step_seconds[key].append(timed_seconds(functools.partial(agent.train_step, batch, agent_step=0), torch_device))
        if on_round is not None:
            on_round()
    frame = arrays["frames"][0, 0]
    action_seconds: dict[tuple[str, str], list[float]] = {key: [] for key in agents}
    for _ in range(_ACTING_ROUNDS):
        for key, (agent, _batch) in agents.items():
            action_seconds[key].append(timed_seconds(functools.partial(_act, agent, frame, _ACTIONS_PER_ROUND), torch_device) / _ACTIONS_PER_ROUND)
    return [
        TrainerTiming(
            method,
            batch_size,
            sequence_length,
            statistics.median(step_seconds[(method, precision)]),
            statistics.median(action_seconds[(method, precision)]),
            str(torch_device),
            gflop[(method, precision)],
            precision,
        )
        for method, precision in agents
    ]


def random_batch_arrays(sequence_length: int, batch_size: int, action_dim: int, image_size: int = 64) -> dict[str, np.ndarray]:
    """A replay sample's arrays filled with random frames, actions and rewards (seed 0), for timing and counting a step."""
    rng = np.random.default_rng(0)
    return {
        "frames": rng.integers(0, 256, (sequence_length, batch_size, 3, image_size, image_size), dtype=np.uint8),
        "actions": rng.uniform(-1, 1, (sequence_length, batch_size, action_dim)).astype(np.float32),
        "rewards": rng.uniform(0, 1, (sequence_length, batch_size)).astype(np.float32),
        "is_last": np.zeros((sequence_length, batch_size), np.float32),
    }


_ACTING_ROUNDS = 5
_ACTIONS_PER_ROUND = 10


def _act(agent: Agent, frame: np.ndarray, actions: int) -> None:
    """``actions`` exploring actions from a fresh policy state, as one episode's first steps."""
    policy_state = agent.initial_policy_state()
    for _ in range(actions):
        _, policy_state = agent.act(frame, policy_state, explore=True)


def timed_seconds(call: Callable[[], object], device: torch.device) -> float:
    """Wall seconds of ``call()``, with the device's queued work finished before the clock stops."""
    _synchronise(device)
    start = time.perf_counter()
    call()
    _synchronise(device)
    return time.perf_counter() - start


def _synchronise(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
