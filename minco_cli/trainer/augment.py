"""Random-shift views of image sequences (Section IV-B)."""

from __future__ import annotations

import torch
from torch.nn import functional as F


def random_shift(images: torch.Tensor, max_shift: float, shift_per: str) -> torch.Tensor:
    """Translate each image by a random sub-pixel offset (bilinear, border padding).

    ``images`` is (T, B, C, H, W). Offsets are uniform in [-max_shift, max_shift] in units of half
    the image side (0.05 = 1.6 pixels at 64x64, the authors' value).
    ``shift_per="sequence"``: one offset per sequence, the same at every time step (the paper);
    ``shift_per="timestep"``: one offset per time step, shared by all sequences (the authors' code,
    whose time-major batch is reshaped as if it were batch-major).
    """
    steps, batch = images.shape[:2]
    if shift_per == "sequence":
        offsets = _uniform((1, batch, 2), max_shift, images).expand(steps, batch, 2)
    elif shift_per == "timestep":
        offsets = _uniform((steps, 1, 2), max_shift, images).expand(steps, batch, 2)
    else:
        raise ValueError(f"augmentation.shift_per must be 'sequence' or 'timestep', got {shift_per!r}")
    flat = images.reshape(steps * batch, *images.shape[2:])
    theta = torch.zeros(steps * batch, 2, 3, dtype=images.dtype, device=images.device)
    theta[:, 0, 0] = 1.0
    theta[:, 1, 1] = 1.0
    theta[:, :, 2] = offsets.reshape(-1, 2)
    grid = F.affine_grid(theta, list(flat.shape), align_corners=False)
    shifted = F.grid_sample(flat, grid, mode="bilinear", padding_mode="border", align_corners=False)
    return shifted.reshape(images.shape)


def _uniform(shape: tuple[int, ...], bound: float, like: torch.Tensor) -> torch.Tensor:
    return (torch.rand(shape, dtype=like.dtype, device=like.device) * 2.0 - 1.0) * bound
