"""Rendering dm-control physics to small frames: a faithful reused camera and a fast variant.

Three paths, chosen by :class:`RenderPath`: ``dm_control`` is dm-control's own (a new camera per
frame, for comparisons), ``faithful`` the default, ``fast`` the ``fast_render`` option.

dm-control's ``physics.render(h, w, camera_id)`` builds a new ``Camera`` (and with it a new
``mjvScene``) on every call. :class:`MujocoRenderer` builds that camera once and reuses it, which
gives the *same pixels* (the model's visual settings are untouched) for less time per frame.

``fast=True`` changes the model's visual quality before the GL context is created, so it applies
to every frame: no multisample anti-aliasing (``offsamples`` 4 -> 0), a 512 px shadow map instead
of dm-control's 2048, and an offscreen buffer the size of the frame instead of 640x480. At 64x64
on a 2-core CPU with llvmpipe this is about 4x dm-control's default frames per second, for a mean
absolute difference of about 1 intensity level (of 255) per pixel channel, mostly on edges that
are no longer anti-aliased (``minco bench envs`` measures both on the machine at hand).
"""

from __future__ import annotations

import os

# MuJoCo must know its GL backend before dm_control is imported; EGL renders headless. A user's
# own MUJOCO_GL (e.g. osmesa, glfw) wins.
os.environ.setdefault("MUJOCO_GL", "egl")

from typing import Literal  # noqa: E402

import numpy as np  # noqa: E402
from dm_control.mujoco.engine import Camera, Physics  # noqa: E402

RenderPath = Literal["dm_control", "faithful", "fast"]

FAST_OFFSAMPLES = 0
FAST_SHADOW_SIZE = 512


class MujocoRenderer:
    """Frames of one camera of one physics; the camera is reused except on the ``dm_control`` path."""

    def __init__(self, physics: Physics, image_size: int, camera_id: int = 0, path: RenderPath = "faithful") -> None:
        if path == "fast":
            apply_fast_render_settings(physics, image_size)
        self._physics = physics
        self._size = image_size
        self._camera_id = camera_id
        self._reused_camera = None if path == "dm_control" else self._new_camera()

    def _new_camera(self) -> Camera:
        return Camera(self._physics, height=self._size, width=self._size, camera_id=self._camera_id)

    def _camera(self) -> Camera:
        return self._reused_camera or self._new_camera()

    def render(self) -> np.ndarray:
        """RGB frame, uint8 (H, W, 3), a fresh array (a reused camera overwrites its buffer)."""
        return self._camera().render().copy()

    def render_segmentation(self) -> np.ndarray:
        """Per-pixel (object id, object type), int32 (H, W, 2); (-1, -1) where the skybox shows."""
        return self._camera().render(segmentation=True).copy()


def apply_fast_render_settings(physics: Physics, image_size: int) -> None:
    """Lower the model's render quality; must run before the physics' GL context exists."""
    visual = physics.model.vis
    visual.quality.offsamples = FAST_OFFSAMPLES
    visual.quality.shadowsize = FAST_SHADOW_SIZE
    visual.global_.offwidth = image_size
    visual.global_.offheight = image_size
