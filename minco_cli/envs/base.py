"""The one environment API the trainer talks to.

Every suite (toy, standard DMC, Distracted DMC, Realistic ManiSkill) exposes the same
Gymnasium-style interface: pixel observations uint8 (3, H, W), actions in [-1, 1],
``reset(seed) -> (obs, info)`` and ``step(action) -> (obs, reward, terminated, truncated, info)``.
Action repeat and the time limit are applied once, here, by :class:`ActionRepeat`, so each suite
implements a single physics/control step and nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class EnvSettings:
    """What a run says about its environment (part of the resolved run config).

    ``time_limit`` and ``action_repeat`` count *environment* (control) steps: the paper's
    DMC episodes are 1000 environment steps, i.e. 500 agent steps with action repeat 2.
    Suite-specific options live in ``options`` (e.g. ``protocol``, ``fast_render``).
    """

    task: str = "toy:reach"
    action_repeat: int = 2
    time_limit: int = 1000
    # the training episodes' limit where it differs from the evaluation's ``time_limit`` (None: the same)
    train_time_limit: int | None = None
    image_size: int = 64
    videos: str | None = None
    eval_videos: str | None = None
    options: dict[str, Any] = field(default_factory=dict)

    def episode_limit(self, mode: Mode) -> int:
        """The time limit of ``mode``'s episodes: ``train_time_limit`` for training where set."""
        return self.train_time_limit if mode == "train" and self.train_time_limit is not None else self.time_limit


@runtime_checkable
class PixelEnv(Protocol):
    """A suite's single control step, before action repeat and time limit.

    ``step`` does not render: the wrapper asks for a frame with ``render()`` only after the last
    inner step of an action repeat, so no frame is rendered and thrown away.
    """

    observation_shape: tuple[int, int, int]
    action_dim: int

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]: ...

    def step(self, action: np.ndarray) -> tuple[float, bool, dict[str, Any]]:
        """Advance one control step; returns (reward, terminated, info)."""
        ...

    def render(self) -> np.ndarray:
        """The current observation, uint8 (3, H, W)."""
        ...

    def close(self) -> None: ...


Mode = Literal["train", "eval"]


class ActionRepeat:
    """Repeats each action ``repeat`` times (rewards summed) and truncates at ``time_limit``.

    This is the environment the trainer sees: Gymnasium-style ``reset``/``step``.
    """

    def __init__(self, env: PixelEnv, repeat: int, time_limit: int) -> None:
        if repeat < 1:
            raise ValueError(f"env.action_repeat must be >= 1, got {repeat}")
        if time_limit < repeat:
            raise ValueError(f"env.time_limit ({time_limit}) must be >= env.action_repeat ({repeat})")
        self.env = env
        self.repeat = repeat
        self.time_limit = time_limit
        self.observation_shape = env.observation_shape
        self.action_dim = env.action_dim
        self._elapsed = 0

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        self._elapsed = 0
        return self.env.reset(seed=seed)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
        total_reward = 0.0
        terminated = truncated = False
        info: dict[str, Any] = {}
        for _ in range(self.repeat):
            reward, terminated, info = self.env.step(action)
            total_reward += float(reward)
            self._elapsed += 1
            truncated = self._elapsed >= self.time_limit
            if terminated or truncated:
                break
        return self.env.render(), total_reward, terminated, truncated and not terminated, info

    def state_dict(self) -> dict[str, Any]:
        """Suite state that must survive a resume (e.g. a video's frame position), if any."""
        inner = getattr(self.env, "state_dict", None)
        return inner() if inner else {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        inner = getattr(self.env, "load_state_dict", None)
        if inner is not None and state:
            inner(state)

    def close(self) -> None:
        self.env.close()
