"""``minco ablate``: the variants of a recipe's base method with components dropped.

The variants are the recipe's toggles applied to the base method only (``--drop tvd`` is the
``minco-no-tvd`` preset, see :func:`~minco_cli.runner.recipe.variant_preset`) with the recipe's
own budget and overrides, so they land next to the full-method runs and hash the same as the
same variants written as a recipe. Jobs already done anywhere are not run again.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from dataclasses import dataclass

from pydantic import ValidationError

from .expand import Grid, Job, expand
from .recipe import COMPONENTS, MethodEntry, Problem, Recipe, RecipeError, RecipeSpec, semantic_problems

DEFAULT_ABLATION_RECIPE = "distracted_dmc"


@dataclass(frozen=True)
class Ablation:
    """The variant jobs to run and the base-method jobs they are compared with."""

    recipe: Recipe
    variants: Grid
    base_jobs: list[Job]


def _base_entry(recipe: Recipe, base: str) -> MethodEntry:
    for method in recipe.spec.methods:
        if base in (method.label, method.preset):
            return method
    labels = [method.label for method in recipe.spec.methods]
    close = difflib.get_close_matches(base, labels, n=3)
    hint = f" Did you mean {', '.join(close)}?" if close else ""
    raise recipe.error([Problem(("methods",), f"base method {base!r} is not in the recipe.{hint} "
                                              f"Its methods: {', '.join(labels)}")])


def _subset(recipe: Recipe, key: str, wanted: Sequence[object] | None, available: Sequence[object]) -> list[object]:
    if not wanted:
        return list(available)
    missing = [item for item in wanted if item not in available]
    if key == "tasks" and missing:
        raise recipe.error([Problem((key,), f"--tasks {', '.join(map(str, missing))} not in the recipe; "
                                            f"its tasks: {', '.join(map(str, available))}")])
    return list(dict.fromkeys(wanted))


def ablation(
    recipe: Recipe,
    drop: Sequence[str],
    *,
    base: str = "minco",
    tasks: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
) -> Ablation:
    """The ablation of ``base`` in ``recipe`` dropping each of ``drop``, on a subset of tasks and seeds.

    ``seeds`` may name seeds the recipe does not list; ``tasks`` must be among the recipe's.
    """
    unknown = [component for component in drop if component not in COMPONENTS]
    if unknown or not drop:
        raise recipe.error([Problem(("toggles",), f"--drop takes one or more of {', '.join(COMPONENTS)}, "
                                                  f"got {', '.join(unknown) or 'nothing'}")])
    entry = _base_entry(recipe, base)
    data = recipe.spec.model_dump()
    data.update(
        methods=[entry.model_dump()],
        toggles=list(dict.fromkeys(drop)),
        tasks=_subset(recipe, "tasks", tasks, recipe.spec.tasks),
        seeds=_subset(recipe, "seeds", seeds, recipe.spec.seeds),
        task_overrides={task: values for task, values in recipe.spec.task_overrides.items()
                        if task in (tasks or recipe.spec.tasks)},
    )
    try:
        spec = RecipeSpec.model_validate(data)
    except ValidationError as error:
        raise RecipeError(recipe.path, [Problem(tuple(issue["loc"]), issue["msg"]) for issue in error.errors()]) from None
    derived = Recipe(path=recipe.path, name=recipe.name, spec=spec, lines=recipe.lines)
    problems = semantic_problems(derived)
    if problems:
        raise derived.error(problems)
    grid = expand(derived)
    variants = [job for job in grid.jobs if "toggle" in job.variables]
    base_jobs = [job for job in grid.jobs if "toggle" not in job.variables]
    return Ablation(recipe=derived, variants=Grid(jobs=variants, duplicates=grid.duplicates), base_jobs=base_jobs)
