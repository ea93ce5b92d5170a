"""The run API: ``train(config, run_dir)`` trains one agent and leaves its results on disk.

The run directory holds ``config.json``, ``metrics.jsonl``, ``progress.json``, ``checkpoint/``,
``replay/`` and, once finished, ``summary.json`` (see ``docs/results-format.md``); after a failed
attempt its caller may leave a ``summary.json`` that says failed, which the next attempt removes.

Resuming: calling ``train`` again on the same directory continues from the last checkpoint.
Checkpoints are taken at episode ends (and after the prefill), hold the models, optimisers,
random-number states, replay counters, loop counters and the byte length of ``metrics.jsonl``;
on resume the metrics file is cut back to that length and the replay forgets rows written after
the checkpoint, so nothing is repeated or lost and no post-checkpoint data leaks into the run.
Environment episodes are reset with seeds derived from (seed, episode index), so a resumed run
meets the same episodes as an uninterrupted one.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from minco_cli.atomic import atomic_write, atomic_write_json, remove_stale_temporaries
from minco_cli.envs import make_env

from .agent import Agent, PolicyState
from .config import EXECUTION_SETTINGS, UNHASHED_SETTINGS, ConfigError, RunConfig, config_from_dict, total_frames
from .errors import ConfigMismatchError, TrainingError
from .prefetch import prefetch_enabled, round_batches
from .replay import SequenceReplay
from .retention import release_after_session
from .world_model import Batch

__all__ = ["TrainingError", "derive_seed", "load_run_config", "resolve_device", "train"]

ProgressCallback = Callable[[dict[str, Any]], None]


def derive_seed(seed: int, *parts: int) -> int:
    """A 32-bit seed determined by ``seed`` and ``parts`` (e.g. stream id and episode index)."""
    return int(np.random.SeedSequence([seed, *parts]).generate_state(1)[0])


_TRAIN_STREAM, _EVAL_STREAM = 0, 1


@dataclass
class LoopState:
    """Loop counters, all in agent steps except where named; saved in every checkpoint."""

    agent_step: int = 0
    episode_index: int = 0
    eval_index: int = 0
    next_train: int = 0
    next_eval: int = 0
    next_checkpoint: int = 0
    prefilled: bool = False
    wall_time: float = 0.0
    last_eval_return: float | None = None
    last_eval_agent_step: int | None = None


class _Run:
    def __init__(self, config: RunConfig, run_dir: Path, progress: ProgressCallback | None) -> None:
        self.config = config
        self.run_dir = run_dir
        self.progress = progress
        self.repeat = config.env.action_repeat
        schedule = config.schedule
        self.total_agent_steps = schedule.total_env_steps // self.repeat
        self.device = resolve_device(config.device)
        if config.threads:
            torch.set_num_threads(config.threads)
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(derive_seed(config.seed, 2))
        self.env = make_env(config.env, seed=config.seed, mode="train")
        self.eval_env = make_env(config.env, seed=config.seed, mode="eval")
        self.action_dim = self.env.action_dim
        self.agent = Agent(config, self.action_dim, self.device)
        self.prefetch = prefetch_enabled(config.replay.prefetch, self.device)
        self.random_policy = config.behavior.policy == "uniform_random"
        capacity = config.replay.capacity or total_frames(config)
        self.replay = SequenceReplay(
            capacity, self.env.observation_shape, self.action_dim, config.replay.storage, run_dir / "replay", config.replay.sampling
        )
        self.loop = LoopState()
        self.session_start = time.monotonic()
        self.metrics_path = run_dir / "metrics.jsonl"
        self.checkpoint_path = run_dir / "checkpoint" / "state.pt"
        self.pending_train_metrics: list[dict[str, float]] = []

    # ---- persistence -------------------------------------------------------------------------

    def restore(self) -> bool:
        """Load the last checkpoint if there is one; returns whether it did."""
        if not self.checkpoint_path.exists():
            self.metrics_path.unlink(missing_ok=True)
            return False
        checkpoint = torch.load(self.checkpoint_path, map_location=self.device, weights_only=False)
        self.agent.load_state_dict(checkpoint["agent"])
        self.agent.load_optimizer_state(checkpoint["optimizers"])
        self.replay.load_state_dict(checkpoint["replay"])
        self.loop = LoopState(**checkpoint["loop"])
        self.session_start = time.monotonic()
        torch.set_rng_state(checkpoint["torch_rng"])
        if checkpoint["cuda_rng"] is not None and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(checkpoint["cuda_rng"])
        self.rng.bit_generator.state = checkpoint["numpy_rng"]
        self.env.load_state_dict(checkpoint["env"])
        self.eval_env.load_state_dict(checkpoint["eval_env"])
        with open(self.metrics_path, "ab") as stream:
            stream.truncate(checkpoint["metrics_bytes"])
        return True

    def checkpoint(self) -> None:
        state = {
            "agent": self.agent.state_dict(),
            "optimizers": self.agent.optimizer_state(),
            "replay": self.replay.state_dict(),
            "loop": {**asdict(self.loop), "wall_time": self.wall_time()},
            "torch_rng": torch.get_rng_state(),
            "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
            "numpy_rng": self.rng.bit_generator.state,
            "env": self.env.state_dict(),
            "eval_env": self.eval_env.state_dict(),
            "metrics_bytes": self.metrics_path.stat().st_size if self.metrics_path.exists() else 0,
        }
        atomic_write(self.checkpoint_path, lambda stream: torch.save(state, stream))

    def wall_time(self) -> float:
        return self.loop.wall_time + time.monotonic() - self.session_start

    def out_of_time(self) -> bool:
        """Whether ``schedule.wall_clock_budget_minutes`` is set and spent."""
        budget = self.config.schedule.wall_clock_budget_minutes
        return budget is not None and self.wall_time() >= budget * 60

    def training_left(self) -> bool:
        """Policy-phase steps are left in the budget of environment steps and in the clock's."""
        return self.loop.agent_step < self.total_agent_steps and not self.out_of_time()

    def log(self, kind: str, **values: Any) -> None:
        record = {
            "kind": kind,
            "env_step": self.loop.agent_step * self.repeat,
            "agent_step": self.loop.agent_step,
            "wall_time": round(self.wall_time(), 3),
            **values,
        }
        with open(self.metrics_path, "a") as stream:
            stream.write(json.dumps(record) + "\n")

    def report_progress(self, prefill_env_step: int | None = None) -> None:
        progress = {
            "phase": "prefill" if prefill_env_step is not None else "train",
            "env_step": self.loop.agent_step * self.repeat,
            "total_env_steps": self.config.schedule.total_env_steps,
            "last_eval_return": self.loop.last_eval_return,
            "wall_time": round(self.wall_time(), 3),
        }
        if prefill_env_step is not None:
            progress.update(prefill_env_step=prefill_env_step, prefill_env_steps=self.config.schedule.prefill_env_steps)
        atomic_write_json(self.run_dir / "progress.json", progress)
        if self.progress is not None:
            self.progress(progress)

    # ---- the loop ----------------------------------------------------------------------------

    def prefill(self) -> None:
        """Random actions until ``prefill_env_steps`` are stored, finishing the last episode."""
        target = self.config.schedule.prefill_env_steps // self.repeat
        stored = 0
        while stored < target:
            stored += self.play_episode(prefill=True)
            self.report_progress(prefill_env_step=min(stored, target) * self.repeat)
        if self.config.schedule.model_warmup_steps and not self.random_policy:
            self.train_round(self.config.schedule.model_warmup_steps, train_actor=False)
        self.loop.prefilled = True
        self.checkpoint()

    def play_episode(self, prefill: bool) -> int:
        """One episode of the training environment into the replay; returns its length.

        The prefill acts at random; afterwards the policy explores, and training and evaluation
        happen whenever they fall due, as in the authors' loop.
        """
        loop = self.loop
        frame, _ = self.env.reset(seed=derive_seed(self.config.seed, _TRAIN_STREAM, loop.episode_index))
        loop.episode_index += 1
        policy_state = self.agent.initial_policy_state()
        episode_return, length, done = 0.0, 0, False
        while not done and (prefill or self.training_left()):
            if prefill:
                action = self.random_action()
            else:
                self.train_and_evaluate_if_due()
                action, policy_state = self.act(frame, policy_state, explore=True)
                loop.agent_step += 1
            next_frame, reward, terminated, truncated, _ = self.env.step(action)
            self.replay.add(frame, action, reward, is_last=False)
            frame, done = next_frame, terminated or truncated
            episode_return += reward
            length += 1
        # a budget that ends mid-episode ends the stored episode there too; its record says so, since
        # its return (after as little as one step when a round spends the clock) is no episode's return
        self.replay.add(frame, np.zeros(self.action_dim, np.float32), 0.0, is_last=True)
        cut = {} if done else {"cut_by_budget": True}
        self.log("episode", phase="prefill" if prefill else "train", length=length, **{"return": episode_return}, **cut)
        return length

    def random_action(self) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, self.action_dim).astype(np.float32)

    def act(self, frame: np.ndarray, policy_state: PolicyState, explore: bool) -> tuple[np.ndarray, PolicyState]:
        """The agent's action, or a uniformly random one under ``behavior.policy: uniform_random``."""
        if self.random_policy:
            return self.random_action(), policy_state
        return self.agent.act(frame, policy_state, explore)

    def train_and_evaluate_if_due(self) -> None:
        loop = self.loop
        if self.random_policy:
            self.evaluate_if_due()
            return
        if loop.agent_step >= loop.next_train:
            self.train_round()
            loop.next_train += self.config.schedule.train_every_env_steps // self.repeat
        self.evaluate_if_due()

    def evaluate_if_due(self) -> None:
        if self.loop.agent_step >= self.loop.next_eval:
            self.evaluate()
            self.loop.next_eval += self.config.schedule.eval_every_env_steps // self.repeat

    def train_round(self, steps: int | None = None, train_actor: bool = True) -> None:
        """``steps`` gradient steps (default ``schedule.train_steps``) and one ``train`` line of their
        averages; a round with ``train_actor`` False is the model warm-up, logged as ``phase: warmup``.
        A spent wall-clock budget ends the round early (no line when no step ran)."""
        schedule = self.config.schedule
        steps = steps or schedule.train_steps
        diagnose_every = self.config.diagnostics.grad_cosine_every
        totals: dict[str, float] = {}
        cosines: list[float] = []
        done_steps = 0

        def next_batch() -> Batch:
            return self.agent.batch_to_device(self.replay.sample(schedule.batch_size, schedule.sequence_length, self.rng))

        with contextlib.closing(round_batches(next_batch, steps, self.out_of_time, self.prefetch)) as batches:
            for step, batch in enumerate(batches):
                diagnose = diagnose_every > 0 and step % diagnose_every == 0
                metrics = self.agent.train_step(batch, self.loop.agent_step, diagnose, train_actor)
                cosine = metrics.pop("grad_cosine", None)
                if cosine is not None:
                    cosines.append(cosine)
                for name, value in metrics.items():
                    totals[name] = totals.get(name, 0.0) + value
                done_steps += 1
        if not done_steps:
            return
        averages: dict[str, Any] = {name: value / done_steps for name, value in totals.items()}
        if cosines:
            averages["grad_cosine"] = cosines
        if not train_actor:
            averages["phase"] = "warmup"
        self.log("train", **averages)
        self.report_progress()

    @torch.no_grad()
    def evaluate(self) -> None:
        loop = self.loop
        returns, successes = [], []
        for episode in range(self.config.schedule.eval_episodes):
            frame, _ = self.eval_env.reset(seed=derive_seed(self.config.seed, _EVAL_STREAM, loop.eval_index, episode))
            policy_state = self.agent.initial_policy_state()
            episode_return, success, done = 0.0, False, False
            while not done:
                action, policy_state = self.act(frame, policy_state, explore=False)
                frame, reward, terminated, truncated, info = self.eval_env.step(action)
                episode_return += reward
                success = success or bool(info.get("success", False))
                done = terminated or truncated
            returns.append(episode_return)
            if "success" in info:
                successes.append(success)
        loop.eval_index += 1
        loop.last_eval_return = float(np.mean(returns))
        loop.last_eval_agent_step = loop.agent_step
        extra = {"eval_success": float(np.mean(successes))} if successes else {}
        self.log("eval", eval_return=loop.last_eval_return, eval_returns=returns, **extra)
        self.report_progress()

    def execute(self, stop_at_env_step: int | None) -> dict[str, Any] | None:
        resumed = self.restore()
        if not self.loop.prefilled:
            self.prefill()
        checkpoint_every = self.config.schedule.checkpoint_every_env_steps // self.repeat
        if not resumed:
            self.loop.next_checkpoint = checkpoint_every
        while self.training_left():
            self.play_episode(prefill=False)
            if self.loop.agent_step >= self.loop.next_checkpoint:
                self.loop.next_checkpoint += checkpoint_every
                self.checkpoint()
                if stop_at_env_step is not None and self.loop.agent_step * self.repeat >= stop_at_env_step:
                    return None
        # only the clock ends training before the budget of environment steps
        stopped_by_clock = self.loop.agent_step < self.total_agent_steps
        if not stopped_by_clock:
            self.evaluate_if_due()
        elif self.loop.last_eval_agent_step != self.loop.agent_step:
            self.evaluate()
        self.checkpoint()
        summary = {
            "status": "done",
            "env_steps": self.loop.agent_step * self.repeat,
            "final_eval_return": self.loop.last_eval_return,
            "wall_time": round(self.wall_time(), 3),
        }
        if stopped_by_clock:
            summary["stopped_by"] = "wall_clock_budget"
        atomic_write_json(self.run_dir / "summary.json", summary)
        return summary

    def close(self) -> None:
        self.env.close()
        self.eval_env.close()


def train(
    config: RunConfig,
    run_dir: Path,
    *,
    progress: ProgressCallback | None = None,
    stop_at_env_step: int | None = None,
) -> dict[str, Any] | None:
    """Train (or resume, or return the summary of a finished run) in ``run_dir``.

    ``stop_at_env_step`` stops at the first checkpoint at or after that many environment steps,
    leaving the run resumable, and returns None. Raises :class:`ConfigError` when the directory
    holds a run of another config and :class:`TrainingError` when training cannot go on. A
    ``summary.json`` that does not say done (a failed attempt's ``{"status": "failed", ...}``)
    is removed, and the run resumes from its last checkpoint.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(run_dir / "checkpoint")  # left by a process killed mid-checkpoint (~32 MB each)
    _write_or_check_config(config, run_dir / "config.json")
    summary_path = run_dir / "summary.json"
    finished = _finished_summary(summary_path)
    if finished is not None:
        return finished
    summary_path.unlink(missing_ok=True)
    run = _Run(config, run_dir, progress)
    try:
        return run.execute(stop_at_env_step)
    finally:
        run.close()
        release_after_session(config.replay.keep, run_dir, done=summary_path.exists())


def _finished_summary(path: Path) -> dict[str, Any] | None:
    """The summary at ``path`` when it says the run is done; None when there is none or it says otherwise."""
    try:
        summary = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    return summary if isinstance(summary, dict) and summary.get("status") == "done" else None


def load_run_config(run_dir: Path) -> RunConfig:
    """The config a run directory was trained with; a ConfigError naming the file where it cannot be read."""
    path = Path(run_dir) / "config.json"
    try:
        tree = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path} does not exist: not a run directory") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ConfigError(f"{path}: not a readable run config ({error})") from None
    if not isinstance(tree, dict):
        raise ConfigError(f"{path}: not a run config (a JSON object)")
    try:
        return config_from_dict(tree)
    except ConfigError as error:
        raise ConfigError(f"{path}: {error}") from None


def _write_or_check_config(config: RunConfig, path: Path) -> None:
    if path.exists():
        existing = json.loads(path.read_text())
        if existing == config.to_dict():
            return
        changed = sorted(key for key in _changed_keys(existing, config.to_dict()) if key not in UNHASHED_SETTINGS + EXECUTION_SETTINGS)
        if changed:
            raise ConfigMismatchError(
                f"{path.parent} already holds a run with a different config (differs in: {', '.join(changed)}); "
                "use another run directory"
            )
    atomic_write_json(path, config.to_dict())


def _changed_keys(old: Any, new: Any, prefix: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        keys = set(old) | set(new)
        return [change for key in keys for change in _changed_keys(old.get(key), new.get(key), f"{prefix}{key}.")]
    return [] if old == new else [prefix.rstrip(".")]


def resolve_device(name: str) -> torch.device:
    """``auto`` (CUDA when torch sees a GPU, else CPU), ``cpu`` or ``cuda``."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device=cuda but torch sees no CUDA device (is a CUDA build of torch installed?)")
    return torch.device(name)
