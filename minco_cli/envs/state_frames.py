"""State frames: a task's state observation written into an image (a diagnostic, not the paper).

With the ``dmc`` option ``state_frames: true`` the environment returns, instead of the camera
image, a frame that carries the task's own state vector, and ``network.encoder: state_code``
reads it back exactly. The whole pipeline (replay, augmentation, world model, behaviour) runs
unchanged on it, so a run with both tells apart what the pixels cost (learning a representation)
from what the rest of the agent costs (learning the dynamics, the reward and the behaviour): an
agent that fails on state frames too does not fail for want of a representation.

Layout: the image is a grid of ``GRID`` x ``GRID`` square cells; value i fills cell
(i // GRID, i % GRID) with one colour. Each value is stored as symlog(v) clipped to
[-SYMLOG_RANGE, SYMLOG_RANGE], quantised to 16 bits: the high byte in red, the low byte in green
(blue stays 0). Cells past the last value code 0. A cell of uniform colour survives the random
shift augmentation (at most 1.6 pixels at 64 x 64) at its centre, where it is read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the environments write these frames without torch; only the model reads them
    import torch

GRID = 8  # cells per side: at most GRID * GRID values
SYMLOG_RANGE = 8.0  # |symlog(v)| <= 8, i.e. |v| up to about 2,980; precision 2.4e-4 near 0
_LEVELS = 65535


def capacity() -> int:
    """How many values a state frame holds."""
    return GRID * GRID


def cell_size(image_size: int) -> int:
    """Pixels per cell side; the centre must lie at least 2 pixels inside the cell."""
    size = image_size // GRID
    if size < 5:
        raise ValueError(f"state frames need image_size >= {5 * GRID} (cells of 5 pixels or more), got {image_size}")
    return size


def encode_state(values: np.ndarray, image_size: int) -> np.ndarray:
    """A state vector (at most ``capacity()`` values) -> uint8 frame (3, image_size, image_size)."""
    values = np.asarray(values, dtype=np.float64).ravel()
    if values.size > capacity():
        raise ValueError(f"a state frame holds at most {capacity()} values; this state has {values.size}")
    padded = np.zeros(capacity())
    padded[: values.size] = values
    symlog = np.clip(np.sign(padded) * np.log1p(np.abs(padded)), -SYMLOG_RANGE, SYMLOG_RANGE)
    codes = np.round((symlog + SYMLOG_RANGE) / (2 * SYMLOG_RANGE) * _LEVELS).astype(np.int64).reshape(GRID, GRID)
    size = cell_size(image_size)
    frame = np.zeros((3, image_size, image_size), np.uint8)
    cells = np.kron(codes, np.ones((size, size), np.int64))
    frame[0, : GRID * size, : GRID * size] = cells >> 8
    frame[1, : GRID * size, : GRID * size] = cells & 255
    return frame


def decode_state(images: torch.Tensor) -> torch.Tensor:
    """Frames (..., 3, H, W) scaled to [-1, 1] (as the world model sees them) -> (..., capacity()) values."""
    size = cell_size(images.shape[-1])
    centres = [cell * size + size // 2 for cell in range(GRID)]
    pixels = ((images[..., :2, :, :][..., centres, :][..., centres] + 1.0) * 127.5).round()
    codes = pixels[..., 0, :, :] * 256 + pixels[..., 1, :, :]
    symlog = codes.flatten(-2) / _LEVELS * (2 * SYMLOG_RANGE) - SYMLOG_RANGE
    return symlog.sign() * symlog.abs().expm1()
