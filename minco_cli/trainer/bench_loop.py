"""``minco bench loop``: where an agent step of the training loop goes, and what an asynchronous loop could win.

An agent step of the policy phase (``_Run.play_episode``) is the agent's ``act``, the environment's
``step`` (action repeat x one control step, then one render) and ``SequenceReplay.add``. The bench
runs exactly that sequence and times four parts of it:

- ``policy``: ``Agent.act`` (encoder, RSSM filter step, actor sample);
- ``physics``: the suite's control steps (``PixelEnv.step``, no render; for Distracted DMC this
  includes advancing the video, an index bump);
- ``render``: the suite's ``render()`` of the kept frame (for Distracted DMC: MuJoCo's frame, the
  background mask and the video compositing);
- ``replay write``: ``SequenceReplay.add`` (memmap storage, as in training).

Physics and render are separated where :class:`~minco_cli.envs.base.ActionRepeat` composes them:
the suite environment under it is wrapped in :class:`TimedSuite`, which times its ``step`` and
``render`` and changes nothing else. What is left of the measured total (the action clip and
repeat loop, Python overhead) is reported as ``other``. Episode resets (one per 500 agent steps)
are not timed. Cases run interleaved in chunks, so the machine's load hits all alike.

The same run measures the two candidates for an asynchronous loop: sampling the next replay batch
(``sample`` + ``batch_to_device``) next to a gradient step, and an evaluation episode next to a
training round of the config's cadence. It then times gradient steps on freshly sampled batches
both ways, each batch sampled in turn and one step ahead in a worker thread (``replay.prefetch``),
taking turns round by round.
"""

from __future__ import annotations

import functools
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch

from minco_cli.commands.envs import DMC_RENDER_PATHS, BenchCase
from minco_cli.envs import ActionRepeat, PixelEnv, make_env, parse_task_id

from .agent import Agent, PolicyState
from .bench import timed_seconds
from .config import RunConfig, ScheduleConfig
from .prefetch import round_batches
from .presets import resolve_config
from .replay import SequenceReplay
from .run import resolve_device
from .world_model import Batch

PARTS = ("policy", "physics", "render", "replay write")
DEFAULT_TASKS = ("dmc:cartpole-balance", "dmc_distracted:cartpole-balance")
DEFAULT_BATCHES = ((16, 32), (50, 50))
MUJOCO_SUITES = ("dmc", "dmc_distracted")
CHUNK_STEPS = 10  # agent steps a case runs before the next case takes its turn
SAMPLE_REPEATS = 5
PREFETCH_ROUNDS = 4  # rounds each way, taking turns, the one that goes first swapping every round

Result = TypeVar("Result")


class PartClock:
    """Seconds spent in each part of :data:`PARTS`, summed over calls."""

    def __init__(self) -> None:
        self.seconds = dict.fromkeys(PARTS, 0.0)

    def call(self, part: str, function: Callable[..., Result], *args: Any) -> Result:
        """``function(*args)``, its wall time added to ``part``."""
        start = time.perf_counter()
        result = function(*args)
        self.seconds[part] += time.perf_counter() - start
        return result

    def clear(self) -> None:
        """Forget the time measured so far (after a warm-up)."""
        self.seconds = dict.fromkeys(PARTS, 0.0)


class TimedSuite:
    """A suite's single control step whose ``step`` counts as physics and ``render`` as render."""

    def __init__(self, env: PixelEnv, clock: PartClock) -> None:
        self.env = env
        self.clock = clock
        self.observation_shape = env.observation_shape
        self.action_dim = env.action_dim

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """The suite's reset, untimed."""
        return self.env.reset(seed=seed)

    def step(self, action: np.ndarray) -> tuple[float, bool, dict[str, Any]]:
        """The suite's control step, timed as physics."""
        return self.clock.call("physics", self.env.step, action)

    def render(self) -> np.ndarray:
        """The suite's observation, timed as render."""
        return self.clock.call("render", self.env.render)

    def close(self) -> None:
        """Close the suite environment."""
        self.env.close()


def loop_cases(tasks: Sequence[str], videos: str | None) -> list[BenchCase]:
    """One case per task; the MuJoCo suites twice, faithful and ``fast_render`` (Distracted DMC: protocol repo)."""
    cases = []
    for task in tasks:
        suite, _ = parse_task_id(task)
        if suite not in MUJOCO_SUITES:
            cases.append(BenchCase(task, task, {}))
            continue
        distracted = suite == "dmc_distracted"
        base = {"protocol": "repo"} if distracted else {}
        for path in ("faithful", "fast_render"):
            options = {**base, **DMC_RENDER_PATHS[path]}
            cases.append(BenchCase(f"{task} {path}", task, options, videos if distracted else None))
    return cases


@dataclass(frozen=True)
class LoopTiming:
    """Where the agent steps of one case went."""

    label: str
    steps: int
    part_seconds: dict[str, float]
    total_seconds: float
    schedule: ScheduleConfig
    action_repeat: int
    episode_agent_steps: int

    def ms_per_step(self, part: str) -> float:
        """Milliseconds per agent step in ``part`` (or ``other``: the total less the parts)."""
        seconds = self.total_seconds - sum(self.part_seconds.values()) if part == "other" else self.part_seconds[part]
        return 1000 * seconds / self.steps

    @property
    def ms_per_step_total(self) -> float:
        return 1000 * self.total_seconds / self.steps

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.total_seconds

    def eval_episode_seconds(self) -> float:
        """An evaluation episode at these speeds: policy, physics and render of every agent step, no replay write."""
        acting = sum(self.part_seconds[part] for part in ("policy", "physics", "render")) / self.steps
        return acting * self.episode_agent_steps

    def round_agent_steps(self) -> int:
        """Agent steps collected between two training rounds."""
        return self.schedule.train_every_env_steps // self.action_repeat

    def training_round_seconds(self, seconds_per_gradient_step: float) -> float:
        """One training round of the config's cadence: its gradient steps and the agent steps collected for it."""
        return self.schedule.train_steps * seconds_per_gradient_step + self.round_agent_steps() * self.total_seconds / self.steps

    def eval_seconds_per_round(self) -> float:
        """Evaluation time that falls on one training round (eval episodes x their cadence)."""
        rounds_per_eval = self.schedule.eval_every_env_steps / self.schedule.train_every_env_steps
        return self.schedule.eval_episodes * self.eval_episode_seconds() / rounds_per_eval

    def render_seconds_per_round(self) -> float:
        """Rendering of one round's agent steps."""
        return self.round_agent_steps() * self.part_seconds["render"] / self.steps

    def eval_share(self, seconds_per_gradient_step: float) -> float:
        """The share of (training round + its evaluation) spent evaluating: what a second process could hide."""
        evaluation = self.eval_seconds_per_round()
        return evaluation / (self.training_round_seconds(seconds_per_gradient_step) + evaluation)

    def render_share(self, seconds_per_gradient_step: float) -> float:
        """The share of a training round spent rendering: what a render process per environment could hide."""
        return self.render_seconds_per_round() / self.training_round_seconds(seconds_per_gradient_step)


@dataclass(frozen=True)
class SamplingTiming:
    """Drawing one replay batch (``sample`` + ``batch_to_device``) next to a gradient step at that batch."""

    batch_size: int
    sequence_length: int
    seconds_per_sample: float
    seconds_per_gradient_step: float
    gradient_step_measured: bool  # False: scaled from the measured batch by frames per batch

    @property
    def overlap_share(self) -> float:
        """The share of (sample + gradient step) that sampling the next batch during the step could hide."""
        return self.seconds_per_sample / (self.seconds_per_sample + self.seconds_per_gradient_step)


@dataclass(frozen=True)
class PrefetchTiming:
    """Seconds per (sample + gradient step), each batch sampled in turn or one step ahead (``replay.prefetch``)."""

    batch_size: int
    sequence_length: int
    rounds: int
    steps_per_round: int
    seconds_in_turn: float  # median over rounds
    seconds_ahead: float

    @property
    def speedup(self) -> float:
        return self.seconds_in_turn / self.seconds_ahead


@dataclass(frozen=True)
class LoopReport:
    """Everything ``minco bench loop`` measured in one run."""

    loops: list[LoopTiming]
    sampling: list[SamplingTiming]
    prefetch: PrefetchTiming
    threads: int
    device: str
    replay_rows: int


class _CaseLoop:
    """One case's environment, agent and replay, stepped as ``_Run.play_episode`` steps them."""

    def __init__(self, case: BenchCase, config: RunConfig, device: torch.device, directory: Path, capacity: int) -> None:
        self.case = case
        self.config = config
        self.clock = PartClock()
        self.total_seconds = 0.0
        self.steps = 0
        env = make_env(config.env, seed=config.seed, mode="train")
        self.env = ActionRepeat(TimedSuite(env.env, self.clock), env.repeat, env.time_limit)
        self.agent = Agent(config, self.env.action_dim, device)
        self.replay = SequenceReplay(capacity, self.env.observation_shape, self.env.action_dim, "memmap", directory)
        self.episode = 0
        self._start_episode()

    def _start_episode(self) -> None:
        self.frame, _ = self.env.reset(seed=self.episode)
        self.episode += 1
        self.policy_state: PolicyState = self.agent.initial_policy_state()

    def run(self, steps: int) -> None:
        """``steps`` agent steps of the policy phase, the parts and the total timed; resets untimed."""
        clock = self.clock
        for _ in range(steps):
            start = time.perf_counter()
            action, self.policy_state = clock.call("policy", self.agent.act, self.frame, self.policy_state, True)
            next_frame, reward, terminated, truncated, _ = self.env.step(action)
            clock.call("replay write", self.replay.add, self.frame, action, reward, False)
            self.total_seconds += time.perf_counter() - start
            self.steps += 1
            self.frame = next_frame
            if terminated or truncated:
                self.replay.add(self.frame, np.zeros(self.env.action_dim, np.float32), 0.0, True)
                self._start_episode()

    def restart_clock(self) -> None:
        """Forget the warm-up's timings."""
        self.clock.clear()
        self.total_seconds = 0.0
        self.steps = 0

    def timing(self) -> LoopTiming:
        env = self.config.env
        return LoopTiming(
            self.case.label, self.steps, dict(self.clock.seconds), self.total_seconds, self.config.schedule,
            env.action_repeat, env.time_limit // env.action_repeat,
        )

    def close(self) -> None:
        self.env.close()


def _filled_replay(rows: int, frame_shape: tuple[int, int, int], action_dim: int, episode_rows: int, directory: Path) -> SequenceReplay:
    """A memmap replay of ``rows`` distinct random rows, in episodes of ``episode_rows``."""
    rng = np.random.default_rng(0)
    replay = SequenceReplay(rows, frame_shape, action_dim, "memmap", directory)
    for row in range(rows):
        frame = rng.integers(0, 256, frame_shape, dtype=np.uint8)
        replay.add(frame, rng.uniform(-1, 1, action_dim).astype(np.float32), float(rng.uniform()), row % episode_rows == episode_rows - 1)
    return replay


def _seconds_per_sample(agent: Agent, replay: SequenceReplay, batch_size: int, length: int, rng: np.random.Generator) -> float:
    start = time.perf_counter()
    for _ in range(SAMPLE_REPEATS):
        agent.batch_to_device(replay.sample(batch_size, length, rng))
    return (time.perf_counter() - start) / SAMPLE_REPEATS


def _seconds_per_gradient_step(agent: Agent, replay: SequenceReplay, batch_size: int, length: int, rng: np.random.Generator) -> float:
    """One gradient step on a sampled batch, after one warm-up step."""
    batch = agent.batch_to_device(replay.sample(batch_size, length, rng))
    agent.train_step(batch, agent_step=0)
    return timed_seconds(functools.partial(agent.train_step, batch, agent_step=0), agent.device)


def time_sampling(
    agent: Agent, replay: SequenceReplay, batches: Sequence[tuple[int, int]], rng: np.random.Generator
) -> list[SamplingTiming]:
    """Each batch's sampling time; a gradient step timed at the first batch, the others scaled by frames per batch."""
    first_size, first_length = batches[0]
    seconds_per_sample = [_seconds_per_sample(agent, replay, size, length, rng) for size, length in batches]
    measured_step = _seconds_per_gradient_step(agent, replay, first_size, first_length, rng)
    return [
        SamplingTiming(size, length, sample, measured_step * (size * length) / (first_size * first_length), index == 0)
        for index, ((size, length), sample) in enumerate(zip(batches, seconds_per_sample))
    ]


def time_prefetch(
    agent: Agent, replay: SequenceReplay, batch_size: int, length: int, steps: int, rng: np.random.Generator
) -> PrefetchTiming:
    """Rounds of ``steps`` gradient steps on sampled batches, sampled in turn and one step ahead taking
    turns, the first of each pair swapping every round (after one warm-up step)."""

    def sample() -> Batch:
        return agent.batch_to_device(replay.sample(batch_size, length, rng))

    def train_round(ahead: bool) -> None:
        for batch in round_batches(sample, steps, lambda: False, ahead):
            agent.train_step(batch, agent_step=0)

    agent.train_step(sample(), agent_step=0)
    seconds: dict[bool, list[float]] = {False: [], True: []}
    for round_index in range(PREFETCH_ROUNDS):
        for ahead in (False, True) if round_index % 2 == 0 else (True, False):
            seconds[ahead].append(timed_seconds(functools.partial(train_round, ahead), agent.device) / steps)
    return PrefetchTiming(batch_size, length, PREFETCH_ROUNDS, steps, statistics.median(seconds[False]), statistics.median(seconds[True]))


def time_loop(
    cases: Sequence[BenchCase],
    *,
    method: str = "minco",
    overrides: dict[str, Any] | None = None,
    steps: int = 200,
    warmup_steps: int = 5,
    batches: Sequence[tuple[int, int]] = DEFAULT_BATCHES,
    replay_rows: int = 5_000,
    threads: int | None = None,
    prefetch_steps: int = 3,
) -> LoopReport:
    """Time ``steps`` agent steps of each case (interleaved, after a warm-up) and the asynchronous-loop candidates.

    Every case runs ``method``'s preset on its task with ``overrides`` (``env.options`` and
    ``env.videos`` come from the case). Sampling and prefetching (rounds of ``prefetch_steps``
    gradient steps at the first batch) are timed on a memmap replay of ``replay_rows`` random rows,
    with the first case's agent.
    """
    if threads:
        torch.set_num_threads(threads)
    longest = max(length for _, length in batches)
    if replay_rows < longest:
        raise ValueError(f"replay_rows ({replay_rows}) must hold a sequence of {longest} rows")
    with tempfile.TemporaryDirectory(prefix="minco-bench-loop-") as scratch:
        loops = []
        try:
            for index, case in enumerate(cases):
                case_overrides = {**(overrides or {}), "env.options": case.options}
                if case.videos is not None:
                    case_overrides["env.videos"] = case.videos
                config = resolve_config(method, case.task, 0, case_overrides)
                capacity = steps + warmup_steps  # episode-end rows wrap the ring, which costs a write like any other
                loops.append(_CaseLoop(case, config, resolve_device(config.device), Path(scratch) / f"case{index}", capacity))
            for loop in loops:
                loop.run(warmup_steps)
                loop.restart_clock()
            for start in range(0, steps, CHUNK_STEPS):
                for loop in loops:
                    loop.run(min(CHUNK_STEPS, steps - start))
            first = loops[0]
            replay = _filled_replay(
                replay_rows, first.env.observation_shape, first.env.action_dim,
                first.config.env.time_limit // first.config.env.action_repeat + 1, Path(scratch) / "sampling",
            )
            rng = np.random.default_rng(0)
            sampling = time_sampling(first.agent, replay, batches, rng)
            prefetch = time_prefetch(first.agent, replay, *batches[0], prefetch_steps, rng)
            return LoopReport(
                [loop.timing() for loop in loops], sampling, prefetch, torch.get_num_threads(), str(first.agent.device), replay_rows
            )
        finally:
            for loop in loops:
                loop.close()
