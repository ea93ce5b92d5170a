"""Sequence replay: each frame stored once as uint8, sequences sampled across or within episodes.

Row i holds frame_i, the action taken at frame_i, the reward that action earned, and whether
frame_i is the last of its episode (its action and reward are then zeros). An episode of N actions
takes N + 1 rows, so frames cost (N + 1) / N of their raw bytes and nothing is stored twice
(no separate next observation). Every row carries its episode's id.

``sampling="across_episodes"`` (the authors' buffer) draws a sequence start uniformly among all
stored rows in write order, so every stored step has the same weight, except the oldest and the
newest ``length - 1`` rows; a sequence may run over an episode's last row into the next episode,
and the world model resets its recurrent state there (``is_last`` marks the boundary).
``sampling="within_episode"`` keeps only the starts whose first and last rows belong to the same
episode (which also rejects sequences that run into rows overwritten by the ring buffer), so the
first and last steps of every episode are sampled less often: on 100-step episodes and 50-row
sequences, step 0 gets 0.04x the average weight and the first quarter 12.5 % of the rows.

Storage is a numpy memmap in the run directory (``storage="memmap"``), written in place, or RAM
(``storage="memory"``). A checkpoint records only the counters for memmap storage (the rows
beyond them are ignored and overwritten after a resume, so data written after the checkpoint
never leaks into the resumed run), and the arrays themselves for memory storage.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


class SequenceReplay:
    def __init__(
        self,
        capacity: int,
        frame_shape: tuple[int, int, int],
        action_dim: int,
        storage: str = "memory",
        directory: Path | None = None,
        sampling: str = "across_episodes",
    ) -> None:
        if storage not in ("memory", "memmap"):
            raise ValueError(f"replay.storage must be 'memory' or 'memmap', got {storage!r}")
        if sampling not in ("across_episodes", "within_episode"):
            raise ValueError(f"replay.sampling must be 'across_episodes' or 'within_episode', got {sampling!r}")
        if storage == "memmap" and directory is None:
            raise ValueError("replay.storage=memmap needs a directory")
        self.capacity = capacity
        self.storage = storage
        self.directory = directory
        self.sampling = sampling
        self.frames = self._array("frames", (capacity, *frame_shape), np.uint8)
        self.actions = self._array("actions", (capacity, action_dim), np.float32)
        self.rewards = self._array("rewards", (capacity,), np.float32)
        self.is_last = self._array("is_last", (capacity,), np.bool_)
        self.episode_ids = self._array("episode_ids", (capacity,), np.int64)
        self.size = 0  # rows holding data
        self.position = 0  # next row to write
        self.episode_id = 0  # id of the episode being written
        self._starts_cache: tuple[tuple[int, int, int], np.ndarray] | None = None

    def _array(self, name: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
        if self.storage == "memory":
            return np.zeros(shape, dtype=dtype)
        assert self.directory is not None
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / f"{name}.bin"
        reuse = path.exists() and path.stat().st_size == np.dtype(dtype).itemsize * int(np.prod(shape))
        return np.memmap(path, dtype=dtype, mode="r+" if reuse else "w+", shape=shape)

    def __len__(self) -> int:
        return self.size

    def add(self, frame: np.ndarray, action: np.ndarray, reward: float, is_last: bool) -> None:
        """Append one row; after ``is_last`` the next row starts a new episode."""
        row = self.position
        self.frames[row] = frame
        self.actions[row] = action
        self.rewards[row] = reward
        self.is_last[row] = is_last
        self.episode_ids[row] = self.episode_id
        self.position = (row + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        if is_last:
            self.episode_id += 1

    def valid_starts(self, length: int) -> np.ndarray:
        """Row indices at which a ``length``-row sequence may start: any run of stored rows in write
        order (``across_episodes``), or one that stays inside one stored episode (``within_episode``)."""
        key = (self.size, self.position, length)
        if self._starts_cache is None or self._starts_cache[0] != key:
            self._starts_cache = (key, self._compute_valid_starts(length))
        return self._starts_cache[1]

    def _compute_valid_starts(self, length: int) -> np.ndarray:
        if self.size < length:
            return np.zeros(0, dtype=np.int64)
        if self.size < self.capacity:
            starts = np.arange(self.size - length + 1)
        else:
            # rows in write order, oldest first; the sequence must not wrap past the write head
            starts = (self.position + np.arange(self.capacity - length + 1)) % self.capacity
        if self.sampling == "across_episodes":
            return starts
        ends = (starts + length - 1) % self.capacity
        return starts[self.episode_ids[starts] == self.episode_ids[ends]]

    def sample(self, batch_size: int, length: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """``batch_size`` sequences of ``length`` rows, time-major: frames (T, B, C, H, W) etc."""
        starts = self.valid_starts(length)
        if len(starts) == 0:
            raise ValueError(f"replay holds no sequence of {length} frames yet ({self.size} rows stored, sampling {self.sampling})")
        return self.sequences(rng.choice(starts, size=batch_size), length)

    def sequences(self, starts: np.ndarray, length: int) -> dict[str, np.ndarray]:
        """The ``length``-row sequences from rows ``starts`` (taken from :meth:`valid_starts`), time-major."""
        rows = (starts[None, :] + np.arange(length)[:, None]) % self.capacity
        return {
            "frames": self.frames[rows],
            "actions": self.actions[rows],
            "rewards": self.rewards[rows],
            "is_last": self.is_last[rows].astype(np.float32),
        }

    def state_dict(self) -> dict[str, Any]:
        """Counters (and, for memory storage, the arrays) as of now."""
        state: dict[str, Any] = {"size": self.size, "position": self.position, "episode_id": self.episode_id}
        if self.storage == "memmap":
            for array in (self.frames, self.actions, self.rewards, self.is_last, self.episode_ids):
                assert isinstance(array, np.memmap)
                array.flush()
        else:
            used = slice(0, self.size)
            state["arrays"] = {name: getattr(self, name)[used].copy() for name in _ARRAYS}
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.size = int(state["size"])
        self.position = int(state["position"])
        self.episode_id = int(state["episode_id"])
        self._starts_cache = None
        for name, values in state.get("arrays", {}).items():
            getattr(self, name)[: len(values)] = values

    def nbytes(self) -> int:
        """Bytes of all arrays at full capacity."""
        return sum(getattr(self, name).nbytes for name in _ARRAYS)


_ARRAYS = ("frames", "actions", "rewards", "is_last", "episode_ids")
