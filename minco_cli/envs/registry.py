"""Task ids (``suite:task``) and the factory that builds an environment from them.

Each suite is a module with ``TASKS`` (the task names it lists) and
``make(task, settings, seed, mode) -> PixelEnv``. Suites are imported lazily so that, say,
ManiSkill's heavy import only happens when a ManiSkill task is used.
"""

from __future__ import annotations

import difflib
import importlib
from types import ModuleType

from .base import ActionRepeat, EnvSettings, Mode

# suite prefix -> module implementing it
SUITE_MODULES: dict[str, str] = {
    "toy": "minco_cli.envs.toy",
    "dmc": "minco_cli.envs.dmc",
    "dmc_distracted": "minco_cli.envs.distracted",
    "maniskill": "minco_cli.envs.maniskill",
}


class UnknownTaskError(ValueError):
    """A task id that no suite provides; the message lists the closest known ids."""


def _suite_module(suite: str) -> ModuleType:
    return importlib.import_module(SUITE_MODULES[suite])


def list_tasks() -> list[str]:
    """Every task id the registry knows, ``suite:task``, sorted."""
    return sorted(
        f"{suite}:{task}" for suite in SUITE_MODULES for task in _suite_module(suite).TASKS
    )


def tasks_with_short_name(name: str) -> list[str]:
    """Every task id whose part after ``suite:`` is ``name`` (``walker-walk`` -> dmc and dmc_distracted)."""
    return [task for task in list_tasks() if task.partition(":")[2] == name]


def _takes(module: ModuleType, task: str) -> bool:
    """Whether a suite module has ``task``: listed in ``TASKS``, or taken by its ``accepts`` (dm-control's)."""
    accepts = getattr(module, "accepts", None)
    return task in module.TASKS or (accepts is not None and accepts(task))


def unlisted_task_hint(name: str) -> str | None:
    """Where ``name`` is a task that suites take without listing it (``cartpole-balance``, which
    dm-control has), the ids to give instead, as a message; else None. A short name stands for
    listed tasks only."""
    unlisted = [f"{suite}:{name}" for suite in SUITE_MODULES
                if name not in _suite_module(suite).TASKS and _takes(_suite_module(suite), name)]
    return f"not a listed task, so give its suite: {' or '.join(unlisted)}" if unlisted else None


def expand_short_task_id(name: str) -> str:
    """``reach`` -> ``toy:reach`` when exactly one task has that short name; anything else unchanged."""
    if ":" in name:
        return name
    matches = tasks_with_short_name(name)
    return matches[0] if len(matches) == 1 else name


def parse_task_id(task_id: str) -> tuple[str, str]:
    """Split ``suite:task`` and check it exists; raise :class:`UnknownTaskError` otherwise."""
    suite, sep, task = task_id.partition(":")
    if sep and suite in SUITE_MODULES and _takes(_suite_module(suite), task):
        return suite, task
    unlisted = None if sep else unlisted_task_hint(task_id)
    if unlisted:
        raise UnknownTaskError(f"unknown task id {task_id!r}: {unlisted}")
    known = list_tasks()
    close = difflib.get_close_matches(task_id, known, n=5, cutoff=0.4)
    hint = f" Did you mean: {', '.join(close)}?" if close else ""
    raise UnknownTaskError(
        f"unknown task id {task_id!r}.{hint} Known tasks: {', '.join(known)} (see `minco envs list`)."
    )


def make_env(settings: EnvSettings, *, seed: int, mode: Mode = "train") -> ActionRepeat:
    """Build the environment for ``settings.task`` with action repeat and time limit applied."""
    suite, task = parse_task_id(settings.task)
    inner = _suite_module(suite).make(task, settings, seed, mode)
    return ActionRepeat(inner, settings.action_repeat, settings.episode_limit(mode))
