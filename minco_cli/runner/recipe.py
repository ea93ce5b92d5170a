"""Recipes: an experiment described once, in YAML, and validated before anything runs.

A recipe names methods (trainer presets, optionally with overrides), tasks and seeds, and
optionally global and per-task overrides, grid axes over any config key, component toggles, a
budget, distractor videos, resources and logging. Every error names the file, the line and the
key, and suggests the closest valid key or value. See :class:`RecipeSpec` for the schema.
"""

from __future__ import annotations

import copy
import difflib
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PositiveInt,
    StrictInt,
    ValidationError,
    ValidationInfo,
    field_validator,
)

from minco_cli.envs import UnknownTaskError, parse_task_id
from minco_cli.envs.registry import expand_short_task_id, tasks_with_short_name
from minco_cli.trainer.config import ConfigError, RunConfig, ScheduleConfig, set_dotted
from minco_cli.trainer.presets import PRESETS

from .paths import REPO_ROOT, UnsafePathError, safe_component

Location = tuple[str | int, ...]

# Component toggles and the preset setting that says whether a method has the component.
COMPONENTS = ("simsiam", "tvd", "inv")

# Config keys the recipe sets through methods/tasks/seeds, never through overrides.
_RESERVED_KEYS = {"method": "methods", "seed": "seeds", "env.task": "tasks"}
VIDEO_KEYS = ("env.videos", "env.eval_videos")
_DEFAULT_TREE = RunConfig().settings_tree()  # every setting, also the sections to_dict() leaves out at their defaults

# Bounds that keep reading and expanding any recipe within seconds and a few hundred MB.
MAX_RECIPE_BYTES = 1_000_000
MAX_DEPTH = 32  # nesting of mappings and lists, aliases followed
MAX_VALUES = 20_000  # keys, items and scalars of the document with every alias expanded
SEED_MAX = 2**31 - 1
DEFAULT_MAX_JOBS = 10_000
MAX_WORKERS = 256
# C0 and C1 control characters other than tab and newline: terminal escapes, NUL, carriage return
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MethodEntry(_Strict):
    """A method of the grid: a trainer preset, an optional label and overrides on top of it."""

    preset: str
    name: str | None = Field(None, description="label used in the run directory; default: the preset")
    overrides: dict[str, Any] = Field(default_factory=dict)

    @property
    def label(self) -> str:
        """The name used in ``results/<recipe>/<label>/``."""
        return self.name or self.preset


def _method_from_string(value: Any) -> Any:
    return {"preset": value} if isinstance(value, str) else value


def _wandb_mode(value: Any) -> Any:
    # YAML 1.1 reads a bare ``off`` as false
    return "off" if value is False else value


class Videos(_Strict):
    """Distractor videos: a directory or glob for training and one for evaluation."""

    train: str | None = None
    eval: str | None = None
    relative_to: Literal["repo", "recipe"] = Field(
        "repo", description="anchor of relative paths: the repository root or the recipe's directory"
    )


class Resources(_Strict):
    """How many jobs run at once and what each gets."""

    workers: PositiveInt = Field(2, le=MAX_WORKERS)
    threads_per_worker: PositiveInt | None = Field(
        None, le=1024, description="null: the CPU cores split between workers"
    )
    gpus: Literal["auto", "off"] = Field("auto", description="auto: one GPU per worker when there are GPUs")
    max_attempts: PositiveInt = Field(3, le=100, description="tries per job before it is marked failed")
    max_jobs: PositiveInt = Field(DEFAULT_MAX_JOBS, description="largest grid this recipe may expand to")
    gpus_per_job: float | None = Field(
        None, gt=0, le=64, description="GPUs per job: 0.25 packs four jobs on a GPU (local, Ray), 2 gives each two; "
        "null: each worker one GPU, shared round-robin when there are more workers than GPUs"
    )
    partition: str | None = Field(None, description="Slurm partition (--backend slurm)")
    time_min: PositiveInt | None = Field(None, description="Slurm time limit per job, minutes (--backend slurm)")


class Logging(_Strict):
    """Where metrics go besides the run directory."""

    wandb: Annotated[Literal["off", "offline", "online"], BeforeValidator(_wandb_mode)] = "off"
    project: str = "minco"
    entity: str | None = None
    csv: bool = Field(True, description="also write metrics.csv next to metrics.jsonl")
    tensorboard: bool = Field(False, description="also write TensorBoard event files to <run>/tensorboard/")


NonEmptyList = Annotated[list[Any], Field(min_length=1)]


class RecipeSpec(_Strict):
    """The recipe schema: the YAML file's top-level keys."""

    name: str | None = Field(None, description="results/<name>/; default: the file's stem")
    description: str = ""
    methods: Annotated[list[Annotated[MethodEntry, BeforeValidator(_method_from_string)]], Field(min_length=1)]
    tasks: Annotated[list[str], Field(min_length=1)]
    # before seeds, so that a seed count can be checked against resources.max_jobs
    resources: Resources = Resources()
    seeds: Annotated[list[Annotated[StrictInt, Field(ge=0, le=SEED_MAX)]], Field(min_length=1)] = [0]
    overrides: dict[str, Any] = Field(default_factory=dict, description="dotted config keys for every job")
    task_overrides: dict[str, dict[str, Any]] = Field(default_factory=dict)
    axes: dict[str, NonEmptyList] = Field(default_factory=dict, description="grid over config keys")
    toggles: list[Literal["simsiam", "tvd", "inv"]] = Field(
        default_factory=list, description="also run each method with this component flipped"
    )
    budget: dict[str, Any] = Field(default_factory=dict, description="schedule.* settings")
    videos: Videos = Videos()
    logging: Logging = Logging()

    @field_validator("tasks", mode="before")
    @classmethod
    def _full_task_ids(cls, value: Any) -> Any:
        """Short task names (``walker-walk``) stand for the one task that has them."""
        return [expand_short_task_id(task) if isinstance(task, str) else task for task in value] if isinstance(value, list) else value

    @field_validator("task_overrides", mode="before")
    @classmethod
    def _full_task_override_ids(cls, value: Any) -> Any:
        return {expand_short_task_id(task) if isinstance(task, str) else task: entry for task, entry in value.items()} if isinstance(value, dict) else value

    @field_validator("seeds", mode="before")
    @classmethod
    def _seeds_from_count(cls, value: Any, info: ValidationInfo) -> Any:
        """``seeds: 5`` means seeds 0..4 and ``seeds: 2-4`` seeds 2, 3, 4; either no more than ``resources.max_jobs``."""
        resources = info.data.get("resources")
        max_jobs = resources.max_jobs if isinstance(resources, Resources) else DEFAULT_MAX_JOBS
        if isinstance(value, str):
            seeds = seed_range(value, max_jobs)
            return value if seeds is None else seeds  # any other string fails as a list
        # bool is an int in Python, so it is left to fail as a list
        if not isinstance(value, int) or isinstance(value, bool):
            return value
        if not 1 <= value <= max_jobs:
            raise ValueError(f"a seed count must be 1 to resources.max_jobs = {max_jobs}, got {value}")
        return list(range(value))


def seed_range(text: str, max_seeds: int) -> list[int] | None:
    """``"2-4"`` -> ``[2, 3, 4]`` (inclusive); None where ``text`` is not ``A-B``; ValueError for a range
    that ends before it starts, holds more than ``max_seeds`` seeds or goes past ``SEED_MAX``."""
    first, dash, last = text.partition("-")
    if not (dash and first.isdigit() and last.isdigit()):
        return None
    start, stop = int(first), int(last)
    if stop < start:
        raise ValueError("the range ends before it starts")
    if stop - start + 1 > max_seeds:
        raise ValueError(f"more than {max_seeds:,} seeds")
    if stop > SEED_MAX:
        raise ValueError(f"a seed must be at most {SEED_MAX}")
    return list(range(start, stop + 1))


_SECTIONS: dict[str, type[BaseModel]] = {"videos": Videos, "resources": Resources, "logging": Logging}


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a recipe, at a location such as ``("methods", 1, "preset")``."""

    location: Location
    message: str


class RecipeError(ValueError):
    """A recipe that cannot run; ``str()`` gives one ``file:line: key: message`` line per problem."""

    def __init__(self, file: Path, problems: list[Problem], lines: Mapping[Location, int] | None = None) -> None:
        self.file = file
        self.problems = problems
        self.lines = dict(lines or {})
        super().__init__("\n".join(self._format(problem) for problem in problems))

    def _format(self, problem: Problem) -> str:
        line = line_of(self.lines, problem.location)
        where = f"{self.file}:{line}" if line else str(self.file)
        key = format_location(problem.location)
        return f"{where}: {key}: {problem.message}" if key else f"{where}: {problem.message}"


@dataclass(frozen=True)
class Recipe:
    """A validated recipe: its spec plus what is needed to report errors found later."""

    path: Path
    name: str
    spec: RecipeSpec
    lines: dict[Location, int] = field(default_factory=dict)
    command_line: dict[str, Any] = field(
        default_factory=dict, metadata={"doc": "--set KEY=VALUE overrides: above every setting of the file"}
    )

    @property
    def video_anchor(self) -> Path:
        """The directory relative video paths are resolved against."""
        return REPO_ROOT if self.spec.videos.relative_to == "repo" else self.path.resolve().parent

    def error(self, problems: list[Problem]) -> RecipeError:
        """A :class:`RecipeError` for this recipe's file, with line numbers."""
        return RecipeError(self.path, problems, self.lines)


def format_location(location: Location) -> str:
    """``("methods", 1, "preset")`` -> ``methods[1].preset``."""
    text = ""
    for part in location:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def line_of(lines: Mapping[Location, int], location: Location) -> int | None:
    """The line of ``location`` or of its closest enclosing key that has one."""
    for end in range(len(location), -1, -1):
        if location[:end] in lines:
            return lines[location[:end]]
    return None


_FLOAT_TAG = "tag:yaml.org,2002:float"
_STRING_TAG = "tag:yaml.org,2002:str"
_MERGE_TAG = "tag:yaml.org,2002:merge"


class _RecipeLoader(yaml.SafeLoader):
    """The safe loader, plus YAML 1.2 floats (PyYAML reads ``8e-5``, no dot, as a string), and
    nesting bounded while composing, long before Python's recursion limit."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        """Compose one node, refusing to go deeper than :data:`MAX_DEPTH`."""
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise yaml.MarkedYAMLError(problem=f"nested deeper than {MAX_DEPTH} levels", problem_mark=mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


_RecipeLoader.add_implicit_resolver(
    _FLOAT_TAG,
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [child for pair in node.value for child in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _expansion_problem(root: yaml.Node) -> str | None:
    """Why the document, with every alias expanded, is too large, too deep or endless; or None.

    Each distinct node is measured once (an explicit stack, no recursion), so an alias bomb
    costs no more than its text.
    """
    size: dict[int, int] = {}  # nodes
    text: dict[int, int] = {}  # characters of the scalars
    depth: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, finished = stack.pop()
        key = id(node)
        if finished:
            children = _children(node)
            size[key] = min(1 + sum(size[id(child)] for child in children), MAX_VALUES + 1)
            own = len(node.value) if isinstance(node, yaml.ScalarNode) else 0
            text[key] = min(own + sum(text[id(child)] for child in children), MAX_RECIPE_BYTES + 1)
            depth[key] = 1 + max((depth[id(child)] for child in children), default=0)
            on_path.discard(key)
            continue
        if key in size:
            continue
        if key in on_path:
            return "an alias refers to a node that contains it (an endless document)"
        on_path.add(key)
        stack.append((node, True))
        stack.extend((child, False) for child in _children(node) if id(child) not in size)
    if size[id(root)] > MAX_VALUES:
        return f"the document holds more than {MAX_VALUES} values once its aliases are expanded"
    if text[id(root)] > MAX_RECIPE_BYTES:
        return f"the document holds more than {MAX_RECIPE_BYTES} characters once its aliases are expanded"
    if depth[id(root)] > MAX_DEPTH:
        return f"the document is nested deeper than {MAX_DEPTH} levels once its aliases are expanded"
    return None


@dataclass
class _Survey:
    """What one walk over a composed recipe finds: the line of every location, and problems."""

    loader: _RecipeLoader
    lines: dict[Location, int] = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)

    def walk(self, node: yaml.Node, location: Location, merged: bool = False) -> None:
        """Record ``node`` at ``location`` and everything under it (``merged``: via a ``<<`` key)."""
        self._line(location, node.start_mark.line + 1, merged)
        if isinstance(node, yaml.ScalarNode):
            self._check_scalar(node, location)
        elif isinstance(node, yaml.MappingNode):
            seen: set[str] = set()
            for key_node, value_node in node.value:
                if key_node.tag == _MERGE_TAG:
                    for source in value_node.value if isinstance(value_node, yaml.SequenceNode) else [value_node]:
                        self.walk(source, location, merged=True)
                    continue
                child = (*location, str(key_node.value))
                if str(key_node.value) in seen and not merged:
                    self.problems.append(Problem(child, "is set twice in this mapping (YAML keeps only the last)"))
                seen.add(str(key_node.value))
                self.walk(value_node, child, merged)
                self._line(child, key_node.start_mark.line + 1, merged)
                if isinstance(key_node, yaml.ScalarNode):
                    self._check_scalar(key_node, child)
        elif isinstance(node, yaml.SequenceNode):
            for index, item in enumerate(node.value):
                self.walk(item, (*location, index), merged)

    def _line(self, location: Location, line: int, merged: bool) -> None:
        if merged:
            self.lines.setdefault(location, line)
        else:
            self.lines[location] = line

    def _check_scalar(self, node: yaml.ScalarNode, location: Location) -> None:
        if node.tag == _STRING_TAG and _CONTROL.search(node.value):
            self.problems.append(Problem(location, f"contains a control character: {node.value!r}"))
        elif node.tag == _FLOAT_TAG and not math.isfinite(self.loader.construct_yaml_float(node)):
            self.problems.append(Problem(location, f"must be a finite number, got {node.value!r}"))


def parse_yaml(path: Path) -> tuple[Any, dict[Location, int], list[Problem]]:
    """The YAML document (safe loader), the line of every key in it, and its problems.

    Bounded before anything walks it (at most :data:`MAX_RECIPE_BYTES` of UTF-8 text, nesting
    :data:`MAX_DEPTH`, :data:`MAX_VALUES` values with aliases expanded), else a :class:`RecipeError`.
    The problems are duplicate keys, control characters in strings and non-finite numbers.
    """
    try:
        with open(path, "rb") as stream:
            raw = stream.read(MAX_RECIPE_BYTES + 1)
    except OSError as error:
        raise RecipeError(path, [Problem((), f"cannot read the recipe: {error.strerror or error}")]) from None
    if len(raw) > MAX_RECIPE_BYTES:
        raise RecipeError(path, [Problem((), f"is larger than {MAX_RECIPE_BYTES} bytes; a recipe is a short text file")])
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = raw.count(b"\n", 0, error.start) + 1
        message = f"is not UTF-8 text (byte 0x{raw[error.start]:02x}); save the recipe as UTF-8"
        raise RecipeError(path, [Problem((), message)], {(): line}) from None
    try:
        loader = _RecipeLoader(text)  # checks every character first
    except yaml.reader.ReaderError as error:
        problem = f"invalid YAML: character {chr(error.character)!r} is not allowed in YAML text"
        raise RecipeError(path, [Problem((), problem)], {(): text.count("\n", 0, error.position) + 1}) from None
    try:
        node = loader.get_single_node()
        if node is None:
            return None, {}, []
        expansion = _expansion_problem(node)
        if expansion:
            raise RecipeError(path, [Problem((), expansion)], {(): node.start_mark.line + 1})
        survey = _Survey(loader)
        survey.walk(node, ())
        data = loader.construct_document(node)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        lines: dict[Location, int] = {(): mark.line + 1} if mark is not None else {}
        problem = getattr(error, "problem", None) or str(error)
        raise RecipeError(path, [Problem((), f"invalid YAML: {problem}")], lines) from None
    finally:
        loader.dispose()
    return data, survey.lines, survey.problems


def load_recipe(path: Path) -> Recipe:
    """Read and validate a recipe file, raising :class:`RecipeError` with every problem found."""
    path = Path(path)
    data, lines, problems = parse_yaml(path)
    if not isinstance(data, dict):
        raise RecipeError(path, [Problem((), "a recipe is a mapping of keys (name, methods, tasks, ...)")], lines)
    try:
        spec = RecipeSpec.model_validate(data)
    except ValidationError as error:
        found = {problem.location for problem in problems}
        problems += [problem for problem in map(_problem_from_pydantic, error.errors()) if problem.location not in found]
    if problems:
        raise RecipeError(path, sorted(problems, key=lambda problem: line_of(lines, problem.location) or 0), lines)
    recipe = Recipe(path=path, name=spec.name or path.stem, spec=spec, lines=lines)
    problems = semantic_problems(recipe)
    if problems:
        raise recipe.error(problems)
    return recipe


def _problem_from_pydantic(issue: Any) -> Problem:
    location: Location = tuple(issue["loc"])
    kind = issue["type"]
    if kind == "extra_forbidden":
        return Problem(location, _unknown_key(str(location[-1]), _known_keys(location[:-1])))
    if kind == "missing":
        return Problem(location, "is required")
    if kind == "too_short":
        return Problem(location, "must list at least one value (the grid would be empty)")
    if kind == "value_error":  # a validator of ours: its message is already complete
        return Problem(location, str(issue["ctx"]["error"]))
    if kind == "literal_error":
        choices = re.findall(r"'([^']*)'", issue["ctx"]["expected"])
        return Problem(location, _unknown_value(issue["input"], choices))
    return Problem(location, f"{issue['msg']} (got {issue['input']!r})")


def _known_keys(parent: Location) -> list[str]:
    if not parent:
        return list(RecipeSpec.model_fields)
    if len(parent) == 1 and parent[0] in _SECTIONS:
        return list(_SECTIONS[str(parent[0])].model_fields)
    if len(parent) == 2 and parent[0] == "methods":
        return list(MethodEntry.model_fields)
    return []


def _unknown_key(key: str, known: list[str]) -> str:
    close = difflib.get_close_matches(key, known, n=3)
    hint = f"did you mean {', '.join(close)}?" if close else f"valid keys: {', '.join(known)}"
    return f"unknown key {key!r}; {hint}"


def _unknown_value(value: Any, choices: list[str]) -> str:
    close = difflib.get_close_matches(str(value), choices, n=3)
    hint = f" Did you mean {', '.join(close)}?" if close else ""
    return f"{value!r} is not one of {', '.join(choices)}.{hint}"


def variant_preset(base: str, component: str) -> str | None:
    """The preset that flips ``component`` of ``base``: ``minco-no-tvd``, ``dreamer-tvd``; None if none.

    Variant presets are named after their base (see :data:`minco_cli.trainer.presets.PRESETS`):
    ``<base>-no-<component>`` removes a component the base has, ``<base>-<component>`` adds one.
    """
    for name in (f"{base}-no-{component}", f"{base}-{component}"):
        if name in PRESETS:
            return name
    return None


def semantic_problems(recipe: Recipe) -> list[Problem]:
    """Everything pydantic cannot see: names, presets, task ids, dotted keys and their clashes."""
    spec = recipe.spec
    problems = _name_problems(recipe)
    problems += _grid_size_problems(spec)
    problems += _method_problems(spec)
    problems += _task_problems(spec)
    problems += _override_key_problems(spec)
    problems += _budget_problems(spec)
    problems += _toggle_problems(spec)
    problems += _clash_problems(spec)
    return problems


def _name_problems(recipe: Recipe) -> list[Problem]:
    try:
        safe_component(recipe.name, "recipe name")
    except UnsafePathError as error:
        return [Problem(("name",), str(error))]
    return []


def grid_factors(spec: RecipeSpec) -> dict[str, int]:
    """How many values each dimension of the grid has; their product is the number of grid points."""
    return {"methods": len(spec.methods), "tasks": len(spec.tasks), "seeds": len(spec.seeds),
            "axes": math.prod(len(values) for values in spec.axes.values()), "toggles": 1 + len(spec.toggles)}


def _grid_size_problems(spec: RecipeSpec) -> list[Problem]:
    factors = grid_factors(spec)
    size, limit = math.prod(factors.values()), spec.resources.max_jobs
    if size <= limit:
        return []
    largest = max(factors, key=lambda name: factors[name])
    shape = " x ".join(f"{count} {name}" for name, count in factors.items())
    return [Problem((largest,), f"the grid has {size} jobs ({shape}), more than resources.max_jobs = {limit}; "
                                "make it smaller or raise resources.max_jobs")]


def _method_problems(spec: RecipeSpec) -> list[Problem]:
    problems = []
    labels: dict[str, int] = {}
    for index, method in enumerate(spec.methods):
        if method.preset not in PRESETS:
            problems.append(Problem(("methods", index, "preset"), _unknown_value(method.preset, list(PRESETS))))
        try:
            safe_component(method.label, "method name")
        except UnsafePathError as error:
            problems.append(Problem(("methods", index, "name"), str(error)))
        if method.label in labels:
            problems.append(
                Problem(("methods", index), f"method {method.label!r} is listed twice; give one a `name:`")
            )
        labels.setdefault(method.label, index)
    return problems


def _task_problems(spec: RecipeSpec) -> list[Problem]:
    problems = []
    for index, task in enumerate(spec.tasks):
        try:
            parse_task_id(task)
            safe_component(task_directory(task), "task id")
        except (UnknownTaskError, UnsafePathError) as error:
            ambiguous = tasks_with_short_name(task) if ":" not in task else []
            message = f"task {task!r} is ambiguous: the short name of {', '.join(ambiguous)}" if ambiguous else str(error)
            problems.append(Problem(("tasks", index), message))
        if spec.tasks.index(task) != index:
            problems.append(Problem(("tasks", index), f"task {task!r} is listed twice"))
    for task in spec.task_overrides:
        if task not in spec.tasks:
            problems.append(Problem(("task_overrides", task), _unknown_value(task, spec.tasks) + " (not in tasks)"))
    return problems


def task_directory(task: str) -> str:
    """The task id as a directory name: ``dmc_distracted:walker-walk`` -> ``dmc_distracted_walker-walk``."""
    return task.replace(":", "_")


def dotted_key_problem(key: str) -> str | None:
    """Why ``key`` is not a settable config key (with the closest valid one), or None."""
    if key in _RESERVED_KEYS:
        return f"{key!r} is set by the recipe's `{_RESERVED_KEYS[key]}`, not by overrides"
    try:
        set_dotted(copy.deepcopy(_DEFAULT_TREE), key, None)
    except ConfigError as error:
        return str(error)
    return None


def _override_sources(spec: RecipeSpec) -> list[tuple[Location, Mapping[str, Any]]]:
    sources: list[tuple[Location, Mapping[str, Any]]] = [(("overrides",), spec.overrides), (("axes",), spec.axes)]
    sources += [(("task_overrides", task), values) for task, values in spec.task_overrides.items()]
    sources += [(("methods", index, "overrides"), method.overrides) for index, method in enumerate(spec.methods)]
    return sources


def _override_key_problems(spec: RecipeSpec) -> list[Problem]:
    problems = []
    for location, values in _override_sources(spec):
        for key in values:
            message = dotted_key_problem(key)
            if message:
                problems.append(Problem((*location, key), message))
    return problems


def _budget_problems(spec: RecipeSpec) -> list[Problem]:
    known = list(ScheduleConfig.model_fields)
    return [Problem(("budget", key), _unknown_key(key, known)) for key in spec.budget if key not in known]


def _toggle_problems(spec: RecipeSpec) -> list[Problem]:
    problems = []
    for index, component in enumerate(spec.toggles):
        for method in spec.methods:
            if method.preset in PRESETS and variant_preset(method.preset, component) is None:
                problems.append(
                    Problem(
                        ("toggles", index),
                        f"no preset flips {component!r} of method {method.preset!r} "
                        f"(looked for {method.preset}-no-{component} and {method.preset}-{component})",
                    )
                )
    return problems


def global_settings(spec: RecipeSpec) -> list[tuple[str, Location, Any]]:
    """(dotted key, where it was written, value) of every setting all jobs get: budget, overrides, videos."""
    settings: list[tuple[str, Location, Any]] = [(f"schedule.{key}", ("budget", key), value) for key, value in spec.budget.items()]
    settings += [(key, ("overrides", key), value) for key, value in spec.overrides.items()]
    for key, attribute in zip(VIDEO_KEYS, ("train", "eval"), strict=True):
        value = getattr(spec.videos, attribute)
        if value is not None:
            settings.append((key, ("videos", attribute), value))
    return settings


def _clash_problems(spec: RecipeSpec) -> list[Problem]:
    seen: dict[str, Location] = {}
    problems = []
    written = [(key, location) for key, location, _ in global_settings(spec)]
    written += [(key, ("axes", key)) for key in spec.axes]
    for key, location in written:
        if key in seen:
            problems.append(Problem(location, f"{key} is already set at {format_location(seen[key])}"))
        seen.setdefault(key, location)
    return problems
