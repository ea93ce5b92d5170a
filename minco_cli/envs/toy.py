"""``toy:reach``: a tiny pixel task that renders in microseconds, for tests and learning checks.

A point moves in the unit square (its velocity is the action) and must reach the target at the
centre. Each episode starts the point at least ``_START_DISTANCE`` from the target; the reward is
dense and smooth everywhere, rising linearly from 0 at ``_REWARD_RADIUS`` (beyond the square's
corners) to 1 on the target, so a world model learns it from few samples. Both are drawn as discs on a
dark background. A random policy scores little; a policy that steers to the target and stays there
scores near ``time_limit / action_repeat``. It is not a benchmark of the paper.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import EnvSettings, Mode

TASKS = ("reach",)

_SPEED = 0.08
_REWARD_RADIUS = 0.75
_START_DISTANCE = 0.35
_TARGET = np.array([0.5, 0.5])


class ToyReach:
    """Single control step of the toy task (no action repeat)."""

    action_dim = 2

    def __init__(self, image_size: int, seed: int) -> None:
        self.observation_shape = (3, image_size, image_size)
        self._size = image_size
        self._rng = np.random.default_rng(seed)
        self._position = np.zeros(2)
        grid = (np.arange(image_size) + 0.5) / image_size
        self._xs, self._ys = np.meshgrid(grid, grid)

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._position = self._rng.uniform(0.05, 0.95, size=2)
        while np.linalg.norm(self._position - _TARGET) < _START_DISTANCE:
            self._position = self._rng.uniform(0.05, 0.95, size=2)
        return self.render(), {}

    def step(self, action: np.ndarray) -> tuple[float, bool, dict[str, Any]]:
        self._position = np.clip(self._position + _SPEED * np.asarray(action, dtype=float), 0.0, 1.0)
        distance = float(np.linalg.norm(self._position - _TARGET))
        reward = max(0.0, 1.0 - distance / _REWARD_RADIUS)
        return reward, False, {"distance": distance}

    def render(self) -> np.ndarray:
        frame = np.full((3, self._size, self._size), 20, dtype=np.uint8)
        # a large agent disc: small objects take a pixel world model many updates to notice
        for centre, colour, radius in ((_TARGET, (40, 220, 40), 0.06), (self._position, (230, 60, 60), 0.15)):
            inside = (self._xs - centre[0]) ** 2 + (self._ys - centre[1]) ** 2 < radius**2
            for channel, value in enumerate(colour):
                frame[channel][inside] = value
        return frame

    def close(self) -> None:
        pass


def make(task: str, settings: EnvSettings, seed: int, mode: Mode) -> ToyReach:
    """Build the toy task; ``mode`` is accepted for API symmetry (train and eval are the same)."""
    del task, mode
    return ToyReach(settings.image_size, seed)
