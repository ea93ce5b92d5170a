"""Environments: one pixel API over the toy task, standard DMC, Distracted DMC and ManiSkill."""

from .base import ActionRepeat, EnvSettings, PixelEnv
from .registry import UnknownTaskError, list_tasks, make_env, parse_task_id

__all__ = [
    "ActionRepeat",
    "EnvSettings",
    "PixelEnv",
    "UnknownTaskError",
    "list_tasks",
    "make_env",
    "parse_task_id",
]
