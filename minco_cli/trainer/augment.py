"""Random-shift views of image sequences (Section IV-B)."""

from __future__ import annotations

import math

import torch
from torch.nn import functional as F


def random_shift(images: torch.Tensor, max_shift: float, shift_per: str) -> torch.Tensor:
    """Translate each image by a random sub-pixel offset (bilinear, border padding).

    ``images`` is (T, B, C, H, W). Offsets are uniform in [-max_shift, max_shift] in units of half
    the image side (0.05 = 1.6 pixels at 64x64, the authors' value).
    ``shift_per="sequence"``: one offset per sequence, the same at every time step (the paper);
    ``shift_per="timestep"``: one offset per time step, shared by all sequences (the authors' code,
    whose time-major batch is reshaped as if it were batch-major).

    Each translation is the one ``F.grid_sample`` makes from a translation grid (bilinear,
    ``padding_mode="border"``, ``align_corners=False``; the authors'), computed as replicate padding,
    a whole-pixel crop and two linear interpolations: the same values to float rounding, 2.5 to 4
    times faster on a CPU (``docs/benchmarks.md``). The offsets are drawn from the CPU's generator
    (on a GPU too), so reading them costs no device sync.
    """
    if shift_per not in ("sequence", "timestep"):
        raise ValueError(f"augmentation.shift_per must be 'sequence' or 'timestep', got {shift_per!r}")
    by_sequence = shift_per == "sequence"
    steps, batch = images.shape[:2]
    height, width = images.shape[-2:]
    offsets = (torch.rand(batch if by_sequence else steps, 2) * 2.0 - 1.0) * max_shift
    pixel_shifts = offsets * torch.tensor([width / 2, height / 2])  # (x, y) in pixels
    margin = math.floor(pixel_shifts.abs().max().item()) + 1  # room for the crop and its next pixel
    padded = F.pad(images.flatten(0, 1), (margin,) * 4, mode="replicate").unflatten(0, (steps, batch))
    shifted = torch.empty_like(images)
    for group, (shift_x, shift_y) in enumerate(pixel_shifts.tolist()):
        index = (slice(None), group) if by_sequence else (group,)
        _translate(padded[index], shift_x, shift_y, margin, out=shifted[index])
    return shifted


def _translate(padded: torch.Tensor, shift_x: float, shift_y: float, margin: int, out: torch.Tensor) -> None:
    """``out[..., y, x]``: the image inside ``padded`` (replicated ``margin`` pixels past each edge)
    sampled bilinearly at (x + shift_x, y + shift_y). Past an edge both neighbours are the edge's
    pixel, which is what clamping the coordinate to the image (border padding) gives."""
    height, width = out.shape[-2:]
    whole_x, whole_y = math.floor(shift_x), math.floor(shift_y)
    left, top = margin + whole_x, margin + whole_y

    def crop(down: int, right: int) -> torch.Tensor:
        return padded[..., top + down : top + down + height, left + right : left + right + width]

    upper = torch.lerp(crop(0, 0), crop(0, 1), shift_x - whole_x)
    lower = torch.lerp(crop(1, 0), crop(1, 1), shift_x - whole_x)
    torch.lerp(upper, lower, shift_y - whole_y, out=out)
