"""What the command line adds to a recipe: ``--set KEY=VALUE`` and ``--methods/--tasks/--seeds``.

``--set`` values sit above every setting of the recipe file (``Recipe.command_line``, applied
last by :mod:`~minco_cli.runner.expand`), so they are part of each job's config and hash. The
filters narrow the recipe's grid; tasks may be given by their short names (``walker-walk`` for
``dmc_distracted:walker-walk``) wherever that names one task. A mistake is a
:class:`CommandLineError` naming the option (``--set kl.aa=1: unknown setting 'kl.aa'; did you
mean kl.a?``), never a line of the recipe file.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import yaml

from minco_cli.envs import list_tasks
from minco_cli.envs.registry import unlisted_task_hint
from minco_cli.trainer.config import ConfigError, RunConfig, set_dotted

from .expand import Grid, expand
from .recipe import _RESERVED_KEYS, DEFAULT_MAX_JOBS, SEED_MAX, VIDEO_KEYS, Recipe, RecipeError, _RecipeLoader, seed_range

_SET_LOCATION = "--set"


class CommandLineError(ValueError):
    """A mistake in a command's options; the message names the option, as a usage error does."""


@dataclass(frozen=True)
class Selection:
    """The command line's part of a grid: overrides on top of the recipe and filters of its grid."""

    sets: dict[str, Any] = field(default_factory=dict)
    methods: list[str] = field(default_factory=list)
    tasks: list[str] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)


def split_values(values: Iterable[str]) -> list[str]:
    """``["a,b", "c"]`` -> ``["a", "b", "c"]``: list options may be repeated or comma-separated."""
    return [item.strip() for value in values for item in value.split(",") if item.strip()]


def parse_value(text: str) -> Any:
    """A ``--set`` value read as a YAML scalar or flow collection, as the same text in a recipe reads
    (``8e-5`` is a float, ``null`` is None, ``[1, 2]`` a list); an empty value is None."""
    if not text.strip():
        return None
    try:
        return yaml.load(text, Loader=_RecipeLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError:
        return text


def _flat_keys(tree: Mapping[str, Any], prefix: str = "") -> list[str]:
    keys = []
    for key, value in tree.items():
        dotted = f"{prefix}{key}"
        keys += _flat_keys(value, f"{dotted}.") if isinstance(value, dict) and value else [dotted]
    return keys


_DEFAULT_TREE = RunConfig().settings_tree()  # every setting, also the sections to_dict() leaves out at their defaults
SETTING_KEYS = _flat_keys(_DEFAULT_TREE)


def closest_settings(key: str, n: int = 3) -> list[str]:
    """The full dotted keys closest to ``key``: by the whole key, else by its last part (``a`` -> ``kl.a``)."""
    close = difflib.get_close_matches(key, SETTING_KEYS, n=n)
    if close:
        return close
    leaf = key.rsplit(".", 1)[-1]
    leaves = difflib.get_close_matches(leaf, [setting.rsplit(".", 1)[-1] for setting in SETTING_KEYS], n=n)
    return [setting for setting in SETTING_KEYS if setting.rsplit(".", 1)[-1] in leaves][:n]


def recipe_spelling(key: str) -> str | None:
    """The setting that a recipe block writes as ``key`` (``budget.batch_size`` -> ``schedule.batch_size``), or None."""
    block, _, rest = key.partition(".")
    if not rest:
        return None
    if block == "budget":
        return f"schedule.{rest}"
    if block == "overrides":
        return rest
    if block == "videos":
        return dict(zip(("train", "eval"), VIDEO_KEYS, strict=True)).get(rest)
    return None


def _is_setting(key: str) -> bool:
    try:
        set_dotted(copy.deepcopy(_DEFAULT_TREE), key, None)
    except ConfigError:
        return False
    return True


def setting_problem(key: str) -> str | None:
    """Why ``key`` is not a config setting, with the closest full dotted keys; None if it is one."""
    if _is_setting(key):
        return None
    setting = recipe_spelling(key)
    if setting is not None and _is_setting(setting):
        # a recipe's block spelling (budget:, videos:, overrides:) typed on the command line
        return f"unknown setting {key!r}; a recipe's {key.partition('.')[0]}: block writes the setting {setting}, which --set takes as {setting}=VALUE"
    close = closest_settings(key)
    hint = f"did you mean {', '.join(close)}?" if close else "`minco config METHOD TASK` lists every setting"
    return f"unknown setting {key!r}; {hint}"


def parse_assignments(assignments: Sequence[str], *, reserved: Mapping[str, str] | None = None) -> dict[str, Any]:
    """``["kl.a=8e-5", "env.videos=clips/"]`` -> ``{"kl.a": 8e-05, ...}``, every key checked.

    ``reserved`` maps keys the command sets through other options to those options' names.
    """
    overrides: dict[str, Any] = {}
    for assignment in assignments:
        key, sep, raw = assignment.partition("=")
        key = key.strip()
        if not sep or not key:
            raise CommandLineError(f"--set expects KEY=VALUE, got {assignment!r}")
        if reserved and key in reserved:
            raise CommandLineError(f"--set {key}: set by {reserved[key]}, not by --set")
        problem = setting_problem(key)
        if problem:
            raise CommandLineError(f"--set {assignment}: {problem}")
        overrides[key] = parse_value(raw)
    return overrides


def parse_seeds(values: Iterable[str]) -> list[int]:
    """``--seeds 0,3 --seeds 7`` -> ``[0, 3, 7]``; ``--seeds 0-4`` -> ``[0, 1, 2, 3, 4]`` (need not be the recipe's)."""
    seeds: list[int] = []
    for text in split_values(values):
        seeds += _seeds_of(text)
    return list(dict.fromkeys(seeds))


def _seeds_of(text: str) -> list[int]:
    """The seeds of one ``--seeds`` value: ``7``, or an inclusive range ``0-4``."""
    try:
        seeds = seed_range(text, DEFAULT_MAX_JOBS)
    except ValueError as error:
        raise CommandLineError(f"--seeds {text}: {error}") from None
    if seeds is not None:
        return seeds
    try:
        seed = int(text)
    except ValueError:
        raise CommandLineError(f"--seeds takes integers or ranges such as 0-4, got {text!r}") from None
    if seed < 0:
        raise CommandLineError(f"--seeds: {seed} is negative")
    if seed > SEED_MAX:
        raise CommandLineError(f"--seeds {text}: a seed must be at most {SEED_MAX}")
    return [seed]


def short_task_name(task: str) -> str:
    """``dmc_distracted:walker-walk`` -> ``walker-walk``."""
    return task.partition(":")[2] or task


def resolve_task(name: str, known: Sequence[str], option: str) -> str:
    """The task of ``known`` that ``name`` names, in full or by its short name when only one has it."""
    if name in known:
        return name
    matches = [task for task in known if short_task_name(task) == name]
    if len(matches) == 1:
        return matches[0]
    if matches:
        raise CommandLineError(f"{option} {name}: ambiguous, it is the short name of {', '.join(matches)}")
    close_short = difflib.get_close_matches(name, [short_task_name(task) for task in known], n=3)
    close = list(dict.fromkeys([task for task in known if short_task_name(task) in close_short]
                               + difflib.get_close_matches(name, known, n=3)))[:5]
    hint = f"did you mean {', '.join(close)}?" if close else f"known: {', '.join(known)}"
    raise CommandLineError(f"{option} {name}: unknown task; {hint}")


def full_task_id(task: str, option: str) -> str:
    """``reach`` -> ``toy:reach`` when one task of ``minco envs list`` has that short name; ids with a
    suite (``dmc:finger-spin``) pass unchanged, for the suite to check."""
    if ":" in task:
        return task
    unlisted = unlisted_task_hint(task)
    if unlisted:
        raise CommandLineError(f"{option} {task}: {unlisted}")
    return resolve_task(task, list_tasks(), option)


def _pick_methods(recipe: Recipe, wanted: Sequence[str]) -> list[Any]:
    methods = recipe.spec.methods
    if not wanted:
        return list(methods)
    labels = [method.label for method in methods]
    for name in wanted:
        if name not in labels:
            close = difflib.get_close_matches(name, labels, n=3)
            hint = f"did you mean {', '.join(close)}? " if close else ""
            raise CommandLineError(f"--methods {name}: not a method of recipe {recipe.name}; {hint}"
                                   f"its methods: {', '.join(labels)}")
    return [method for method in methods if method.label in wanted]


def _absolute_videos(sets: Mapping[str, Any]) -> dict[str, Any]:
    """Video paths given on the command line are relative to the current directory."""
    return {key: os.path.abspath(os.path.expanduser(value)) if key in VIDEO_KEYS and isinstance(value, str) else value
            for key, value in sets.items()}


def apply_selection(recipe: Recipe, selection: Selection) -> Recipe:
    """``recipe`` narrowed to the selected methods, tasks and seeds, with the ``--set`` values on top."""
    spec = recipe.spec
    tasks = list(dict.fromkeys(resolve_task(name, spec.tasks, "--tasks") for name in selection.tasks)) or spec.tasks
    narrowed = spec.model_copy(update={
        "methods": _pick_methods(recipe, selection.methods),
        "tasks": tasks,
        "seeds": selection.seeds or spec.seeds,
        "task_overrides": {task: values for task, values in spec.task_overrides.items() if task in tasks},
    })
    command_line = {**recipe.command_line, **_absolute_videos(selection.sets)}
    return dataclasses.replace(recipe, spec=narrowed, command_line=command_line)


def parse_selection(sets: Sequence[str], methods: Sequence[str] = (), tasks: Sequence[str] = (),
                    seeds: Sequence[str] = ()) -> Selection:
    """The options of ``minco run`` / ``minco ablate`` as a :class:`Selection`."""
    return Selection(
        sets=parse_assignments(sets, reserved={key: f"--{option}" for key, option in _RESERVED_KEYS.items()}),
        methods=split_values(methods),
        tasks=split_values(tasks),
        seeds=parse_seeds(seeds),
    )


def as_command_line_error(error: RecipeError, recipe: Recipe) -> CommandLineError | None:
    """The problems of ``error`` that a ``--set`` value caused, as a command-line error; None if none."""
    messages = [f"--set {problem.location[1]}={recipe.command_line[str(problem.location[1])]}: {problem.message}"
                for problem in error.problems if problem.location[:1] == (_SET_LOCATION,)]
    return CommandLineError("\n".join(messages)) if messages else None


def expand_recipe(recipe: Recipe) -> Grid:
    """:func:`expand`, with a bad ``--set`` value reported as a command-line mistake."""
    try:
        return expand(recipe)
    except RecipeError as error:
        raise as_command_line_error(error, recipe) or error from None
