"""The random shift is the translation ``F.grid_sample`` makes (bilinear, border padding), the authors' form."""

from __future__ import annotations

import pytest
import torch
from torch.nn import functional as F

from minco_cli.trainer.augment import random_shift


def _grid_sample_translation(images: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
    """The reference: ``images`` (T, B, C, H, W) translated by ``offsets`` (T, B, 2), in units of half
    the image side, through an affine translation grid."""
    flat = images.flatten(0, 1)
    theta = torch.zeros(flat.shape[0], 2, 3)
    theta[:, 0, 0] = theta[:, 1, 1] = 1.0
    theta[:, :, 2] = offsets.reshape(-1, 2)
    grid = F.affine_grid(theta, list(flat.shape), align_corners=False)
    return F.grid_sample(flat, grid, mode="bilinear", padding_mode="border", align_corners=False).reshape(images.shape)


# 0.05: the authors' shift, under a pixel here; 0.4: up to 4 pixels, so the whole-pixel crop moves too
@pytest.mark.parametrize(("shift_per", "max_shift"), [("sequence", 0.05), ("timestep", 0.05), ("sequence", 0.4), ("timestep", 0.4)])
def test_random_shift_matches_the_grid_sample_translation(shift_per: str, max_shift: float) -> None:
    steps, batch = 5, 3
    images = torch.rand(steps, batch, 3, 16, 20) * 2.0 - 1.0  # not square: x and y must not be swapped
    torch.manual_seed(7)
    shifted = random_shift(images, max_shift, shift_per)
    torch.manual_seed(7)  # the same draw of offsets, expanded as the paper's / the authors' pairing says
    drawn = (torch.rand(batch if shift_per == "sequence" else steps, 2) * 2.0 - 1.0) * max_shift
    offsets = drawn.expand(steps, batch, 2) if shift_per == "sequence" else drawn[:, None].expand(steps, batch, 2)
    torch.testing.assert_close(shifted, _grid_sample_translation(images, offsets), atol=1e-5, rtol=0)
