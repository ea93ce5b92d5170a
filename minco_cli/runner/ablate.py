"""``minco ablate``: the variants of a recipe's base method with components dropped.

The variants are the recipe's toggles applied to the base method only (``--drop tvd`` is the
``minco-no-tvd`` preset, see :func:`~minco_cli.runner.recipe.variant_preset`) with the recipe's
own budget and overrides, so they land next to the full-method runs and hash the same as the
same variants written as a recipe. Jobs already done anywhere are not run again.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from minco_cli.trainer.presets import PRESETS

from .expand import Grid, Job
from .overrides import CommandLineError, Selection, apply_selection, expand_recipe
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


def _variant_problems(base: MethodEntry, drop: Sequence[str], add: Sequence[str]) -> list[str]:
    """Why a component cannot be dropped from (or added to) the base method's preset."""
    problems = []
    for component in drop:
        if f"{base.preset}-no-{component}" not in PRESETS:
            transfer = f"{base.preset}-{component}"
            hint = f"; {transfer}, which adds it, is a transfer: --add {component}" if transfer in PRESETS else ""
            problems.append(f"--drop {component}: {base.preset} has no {component} to drop{hint}")
    for component in add:
        if f"{base.preset}-no-{component}" in PRESETS:
            problems.append(f"--add {component}: {base.preset} already has {component} (--drop {component} removes it)")
        elif f"{base.preset}-{component}" not in PRESETS:
            problems.append(f"--add {component}: no preset adds {component} to {base.preset}")
    return problems


def ablation(
    recipe: Recipe,
    drop: Sequence[str],
    *,
    add: Sequence[str] = (),
    base: str = "minco",
    tasks: Sequence[str] = (),
    seeds: Sequence[int] = (),
    sets: Mapping[str, Any] | None = None,
) -> Ablation:
    """The ablation of ``base`` in ``recipe`` dropping each of ``drop`` (or adding each of ``add``, a
    transfer such as ``dreamer-tvd``), on a subset of tasks and seeds, with ``--set`` values on top.

    ``seeds`` may name seeds the recipe does not list; ``tasks`` must be among the recipe's (short
    names accepted).
    """
    # the components come from the command line, not the recipe: the error names the option
    unknown = [f"--{flag} {component}" for flag, components in (("drop", drop), ("add", add))
               for component in components if component not in COMPONENTS]
    if unknown or not (drop or add):
        what = f"{', '.join(unknown)}: not a component" if unknown else "nothing to ablate"
        raise CommandLineError(f"{what}; --drop (and --add) take one or more of {', '.join(COMPONENTS)}")
    entry = _base_entry(recipe, base)
    problems = _variant_problems(entry, drop, add)
    if problems:
        raise CommandLineError("\n".join(problems))
    selected = apply_selection(recipe, Selection(sets=dict(sets or {}), tasks=list(tasks), seeds=list(seeds)))
    data = selected.spec.model_dump()
    data.update(methods=[entry.model_dump()], toggles=list(dict.fromkeys((*drop, *add))))
    try:
        spec = RecipeSpec.model_validate(data)
    except ValidationError as error:
        raise RecipeError(recipe.path, [Problem(tuple(issue["loc"]), issue["msg"]) for issue in error.errors()]) from None
    derived = dataclasses.replace(selected, spec=spec)
    problems_found = semantic_problems(derived)
    if problems_found:
        raise derived.error(problems_found)
    grid = expand_recipe(derived)
    variants = [job for job in grid.jobs if "toggle" in job.variables]
    base_jobs = [job for job in grid.jobs if "toggle" not in job.variables]
    return Ablation(recipe=derived, variants=Grid(jobs=variants, duplicates=grid.duplicates), base_jobs=base_jobs)
