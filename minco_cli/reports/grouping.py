"""How runs are grouped into table cells and figure lines: methods, suites, tasks, settings.

A cell (or a line) is one method on one task over seeds. Sweeps of the time-varying KL weight
(runs of one method and task that differ in ``kl.a``, ``kl.b`` or ``kl.c``) are not seeds of one
another: such a group is split by setting, and tables and curves use one *primary* setting per
cell (see :func:`group_runs`), while the hyperparameter figure shows the sweep itself.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from .load import Run
from .paper import PaperNumbers

# The paper's three methods, in Table I's column order.
BASE_METHODS = ("dreamer", "repo", "minco")
# The settings a sweep varies (Fig. 10); they distinguish runs that are not seeds of one another.
SWEEP_KEYS = ("kl.a", "kl.b", "kl.c")
SUITE_ORDER = ("dmc", "dmc_distracted", "maniskill", "toy")
SUITE_LABELS = {
    "dmc": "Standard DMC",
    "dmc_distracted": "Distracted DMC",
    "maniskill": "Realistic ManiSkill",
    "toy": "Toy",
}
# Suites that share their tasks and are shown side by side, as in Table I.
_SUITE_FAMILIES = {"dmc_distracted": "dmc"}
# Table I's row order; other tasks follow alphabetically.
PAPER_TASK_ORDER = ("walker-stand", "walker-walk", "walker-run", "cheetah-run", "cartpole-swingup", "hopper-stand")

Setting = tuple[Any, ...]


@dataclass(frozen=True)
class RunGroup:
    """The runs of one method on one task that a cell or a line summarises."""

    method: str
    task: str
    setting: Setting
    runs: tuple[Run, ...]
    # Other settings of the same method and task, left out of this group: (description, runs).
    left_out: tuple[tuple[str, int], ...] = ()


def variant_of(method: str) -> str | None:
    """The paper method a variant derives from (``minco`` for ``minco-no-inv``), else None."""
    bases = [base for base in BASE_METHODS if method.startswith(f"{base}-")]
    return max(bases, key=len) if bases else None


def main_methods(methods: Iterable[str]) -> list[str]:
    """Methods that get a Table I column: the paper's, in its order, then others that are no variant."""
    present = set(methods)
    others = sorted(method for method in present if method not in BASE_METHODS and variant_of(method) is None)
    return [method for method in BASE_METHODS if method in present] + others


def ordered_methods(methods: Iterable[str]) -> list[str]:
    """Table I's methods (:func:`main_methods`), then the variants grouped by their paper method."""
    present = set(methods)
    base_of = {method: base for method in present if (base := variant_of(method)) is not None}
    return main_methods(present) + sorted(base_of, key=lambda method: (BASE_METHODS.index(base_of[method]), method))


def variants_by_base(methods: Iterable[str]) -> dict[str, list[str]]:
    """Each paper method present with variants -> its variants, sorted."""
    present = set(methods)
    grouped: dict[str, list[str]] = defaultdict(list)
    for method in sorted(present):
        base = variant_of(method)
        if base is not None and base in present:
            grouped[base].append(method)
    return {base: grouped[base] for base in BASE_METHODS if base in grouped}


def suite_family(suite: str) -> str:
    """The table a suite's cells go to: standard and Distracted DMC share one."""
    return _SUITE_FAMILIES.get(suite, suite)


def suite_sort_key(suite: str) -> tuple[int, str]:
    """Known suites first, in the paper's order."""
    return (SUITE_ORDER.index(suite) if suite in SUITE_ORDER else len(SUITE_ORDER), suite)


def task_sort_key(task_name: str) -> tuple[int, str]:
    """Table I's tasks first, in its row order."""
    order = PAPER_TASK_ORDER.index(task_name) if task_name in PAPER_TASK_ORDER else len(PAPER_TASK_ORDER)
    return (order, task_name)


def task_id_sort_key(task: str) -> tuple[tuple[int, str], tuple[int, str]]:
    """Sort full task ids by suite, then by Table I's row order."""
    suite, _, name = task.partition(":")
    return (suite_sort_key(suite), task_sort_key(name))


def setting_of(run: Run) -> Setting:
    """The sweep settings of a run, in :data:`SWEEP_KEYS` order."""
    return tuple(run.setting(key) for key in SWEEP_KEYS)


def describe_setting(setting: Setting) -> str:
    """``kl.a=8e-05, kl.b=5, kl.c=0.15`` (absent keys left out)."""
    parts = [describe_value(key, value) for key, value in zip(SWEEP_KEYS, setting, strict=True) if value is not None]
    return ", ".join(parts) or "default"


def describe_value(key: str, value: Any) -> str:
    """``kl.a=8e-05``: floats in their shortest form."""
    return f"{key}={value:g}" if isinstance(value, float) else f"{key}={value}"


def group_runs(runs: Sequence[Run], paper: PaperNumbers | None = None) -> dict[tuple[str, str], RunGroup]:
    """One :class:`RunGroup` per (method, task), holding its primary setting's runs.

    The primary setting is the one with the most runs; ties go to the paper's Table II values
    for the task, then to the first in sorted order. The other settings are recorded in
    ``left_out`` so that a report can say what it did not average in.
    """
    groups = {}
    for (method, task), by_setting in settings_by_cell(runs).items():
        preferred = _paper_setting(paper, task)
        primary = min(
            by_setting,
            key=lambda setting: (-len(by_setting[setting]), setting != preferred, describe_setting(setting)),
        )
        left_out = tuple(
            (describe_setting(setting), len(by_setting[setting]))
            for setting in sorted(by_setting, key=describe_setting)
            if setting != primary
        )
        groups[(method, task)] = RunGroup(method, task, primary, tuple(by_setting[primary]), left_out)
    return groups


def settings_by_cell(runs: Sequence[Run]) -> dict[tuple[str, str], dict[Setting, list[Run]]]:
    """Every setting of every (method, task), for the sweep figure."""
    grouped: dict[tuple[str, str], dict[Setting, list[Run]]] = defaultdict(lambda: defaultdict(list))
    for run in runs:
        grouped[(run.method, run.task)][setting_of(run)].append(run)
    return {cell: dict(by_setting) for cell, by_setting in grouped.items()}


def _paper_setting(paper: PaperNumbers | None, task: str) -> Setting | None:
    parameters = paper.kl_for(task) if paper else None
    return None if parameters is None else (parameters.a, parameters.b, parameters.c)
