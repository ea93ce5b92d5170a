"""Expansion: a recipe becomes the list of jobs it describes, each fully resolved and hashed.

Order is deterministic: methods x tasks x seeds x axes x toggles, each in the order the recipe
lists it, axes in the order their keys appear. The command line's ``--set`` values (``Recipe.command_line``)
come last, above every setting of the file. A job's hash is the SHA-256 of the canonical JSON
of its resolved config, so the same job has the same hash on every machine and under every recipe.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from minco_cli.envs.options import EnvOptionError, check_task_options
from minco_cli.envs.videos import VideoSourceError, check_video_source
from minco_cli.trainer.config import UNHASHED_SETTINGS, ConfigError, policy_of, read_settings, reads_every_setting, reads_setting
from minco_cli.trainer.presets import resolve_config

from .paths import REPO_ROOT
from .recipe import VIDEO_KEYS, Location, MethodEntry, Problem, Recipe, global_settings, task_directory, variant_preset


@dataclass(frozen=True)
class Job:
    """One training run: what it is, its resolved config, its hash and its run directory."""

    recipe: str
    method: str
    preset: str
    task: str
    seed: int
    variables: dict[str, Any]
    config: dict[str, Any]
    hash: str
    run_dir: str

    @property
    def short_hash(self) -> str:
        """The 8 hex digits in the run directory's name."""
        return self.hash[:8]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form, as stored in the queue and sent to workers."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Job:
        """Inverse of :meth:`to_dict`."""
        return cls(**data)


# A resolved config larger than this comes from a runaway value (e.g. aliases in env.options);
# the whole grid's configs are bounded too (10,000 ordinary jobs take about 14 MB).
MAX_CONFIG_BYTES = 64 * 1024
MAX_GRID_CONFIG_BYTES = 32 * 1024 * 1024
# Distinct problems reported for one recipe; the rest are counted.
MAX_PROBLEMS = 50


@dataclass(frozen=True)
class Grid:
    """The jobs of a recipe, and how many grid points repeated an earlier job."""

    jobs: list[Job]
    duplicates: int


def canonical_json(value: Any) -> str:
    """The one JSON text of ``value``: sorted keys, no spaces, ASCII, no NaN."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def hash_view(config: Mapping[str, Any]) -> dict[str, Any]:
    """``config`` as hashed: video paths relative to the repository root, so checkouts agree, and
    without the settings that only decide what stays on disk or how batches are fetched (``UNHASHED_SETTINGS``)."""
    view = json.loads(canonical_json(config))
    for key in UNHASHED_SETTINGS:
        section, leaf = key.split(".")
        view.get(section, {}).pop(leaf, None)
    for key in VIDEO_KEYS:
        section, leaf = key.split(".")
        value = view.get(section, {}).get(leaf)
        if isinstance(value, str) and os.path.isabs(value):
            view[section][leaf] = Path(os.path.relpath(value, REPO_ROOT)).as_posix()
    return view


def config_hash(config: Mapping[str, Any]) -> str:
    """SHA-256 hex digest of the canonical JSON of :func:`hash_view` of ``config``."""
    return hashlib.sha256(canonical_json(hash_view(config)).encode()).hexdigest()


def job_identity(job: Job) -> str:
    """What makes two jobs one experiment: the hash of the settings its policy reads, which is the
    job's own hash where it reads them all (so it is computed once)."""
    if reads_every_setting(policy_of(job.config)):
        return job.hash
    return config_hash(read_settings(job.config))


def anchor_path(value: str, anchor: Path) -> str:
    """``value`` (a path or glob) made absolute against ``anchor`` and normalised."""
    expanded = os.path.expanduser(value)
    return os.path.normpath(expanded if os.path.isabs(expanded) else os.path.join(anchor, expanded))


def expand(recipe: Recipe) -> Grid:
    """Every job of ``recipe`` in order, duplicates dropped: a job with the hash of an earlier one,
    or one that differs from an earlier one only in settings its policy never reads (a ``random``
    job under each value of a ``kl.a`` axis is one job: the first).

    Each job's config is resolved and checked (settings, env options, video sources); every
    distinct problem of the whole grid is raised at once as a :class:`RecipeError`.
    """
    jobs: list[Job] = []
    seen: set[str] = set()
    duplicates = 0
    problems: dict[Problem, str] = {}  # each distinct problem, with the first job that has it
    checks = _GridChecks(recipe)
    for outcome in _iterate_jobs(recipe, checks):
        if isinstance(outcome, _JobProblem):
            problems.setdefault(outcome.problem, outcome.job)
            if checks.config_bytes > MAX_GRID_CONFIG_BYTES:
                break  # expanding further would only take more time and memory
            continue
        identity = job_identity(outcome)
        if identity in seen:
            duplicates += 1
            continue
        seen.add(identity)
        jobs.append(outcome)
    if problems:
        found = [Problem(problem.location, f"{problem.message} ({job})") for problem, job in problems.items()]
        if len(found) > MAX_PROBLEMS:
            found = [*found[:MAX_PROBLEMS], Problem((), f"... and {len(found) - MAX_PROBLEMS} more problems")]
        raise recipe.error(found)
    return Grid(jobs=jobs, duplicates=duplicates)


@dataclass(frozen=True)
class _JobProblem:
    """A problem with one grid point's config, and which job it is (``method M, task T, seed S``)."""

    problem: Problem
    job: str


class _GridChecks:
    """Checks across the grid: env options and video sources (each distinct one checked once)
    and the size of the resolved configs."""

    def __init__(self, recipe: Recipe) -> None:
        self._anchor = "the repository root" if recipe.spec.videos.relative_to == "repo" else "the recipe's directory"
        self._options: dict[str, str | None] = {}
        self._videos: dict[str, str | None] = {}
        self.config_bytes = 0

    def size_problem(self, config: Mapping[str, Any], settings: Mapping[str, tuple[Location, Any]]) -> Problem | None:
        """A problem if ``config`` is too large, or makes the grid's configs too large; else None."""
        size = len(canonical_json(config))
        self.config_bytes += size
        if size > MAX_CONFIG_BYTES:
            message = f"the resolved config is larger than {MAX_CONFIG_BYTES} bytes"
        elif self.config_bytes > MAX_GRID_CONFIG_BYTES:
            message = f"the grid's resolved configs add up to more than {MAX_GRID_CONFIG_BYTES} bytes"
        else:
            return None
        largest = max(settings, key=lambda key: len(canonical_json(settings[key][1])), default=None)
        return Problem(settings[largest][0] if largest else (), message)

    def options_problem(self, task: str, options: dict[str, Any]) -> str | None:
        """Why the task's suite refuses ``options``, or None."""
        key = canonical_json([task, options])
        if key not in self._options:
            try:
                check_task_options(task, options)
                self._options[key] = None
            except EnvOptionError as error:
                self._options[key] = str(error)
        return self._options[key]

    def video_problem(self, source: str, written: str) -> str | None:
        """Why the video source (a directory or glob, ``written`` as in the recipe) cannot be used, or None."""
        if source not in self._videos:
            try:
                check_video_source(source)
                self._videos[source] = None
            except OSError as error:
                self._videos[source] = self._video_message(str(error).rstrip("."), None, written)
            except VideoSourceError as error:
                self._videos[source] = self._video_message(error.reason, error.hint, written)
        return self._videos[source]

    def _video_message(self, reason: str, hint: str | None, written: str) -> str:
        """The reason, the note on where relative paths start (where ``written`` is one), and the hint."""
        if not os.path.isabs(os.path.expanduser(written)):
            reason = f"{reason} (relative paths are taken from {self._anchor})"
        return f"{reason}; {hint}" if hint else reason


def _iterate_jobs(recipe: Recipe, checks: _GridChecks) -> Iterator[Job | _JobProblem]:
    spec = recipe.spec
    shared = {key: (location, value) for key, location, value in global_settings(spec)}
    axis_keys = list(spec.axes)
    axis_points = list(itertools.product(*(enumerate(spec.axes[key]) for key in axis_keys)))
    toggles: list[str | None] = [None, *spec.toggles]
    for method_index, method in enumerate(spec.methods):
        for task in spec.tasks:
            settings = dict(shared)
            for key, value in spec.task_overrides.get(task, {}).items():
                settings[key] = (("task_overrides", task, key), value)
            for key, value in method.overrides.items():
                settings[key] = (("methods", method_index, "overrides", key), value)
            for seed in spec.seeds:
                for point in axis_points:
                    point_settings = dict(settings)
                    for key, (value_index, value) in zip(axis_keys, point, strict=True):
                        point_settings[key] = (("axes", key, value_index), value)
                    for key, value in recipe.command_line.items():
                        point_settings[key] = (("--set", key), value)
                    for toggle in toggles:
                        yield _make_job(recipe, checks, method_index, method, task, seed, point_settings, toggle)


def _make_job(
    recipe: Recipe,
    checks: _GridChecks,
    method_index: int,
    method: MethodEntry,
    task: str,
    seed: int,
    settings: Mapping[str, tuple[Location, Any]],
    toggle: str | None,
) -> Job | _JobProblem:
    """The job of one grid point, or the first problem with its config."""
    preset, label = method.preset, method.label
    if toggle is not None:
        preset = variant_preset(method.preset, toggle) or method.preset
        label = f"{method.label}{preset[len(method.preset):]}"
    overrides = {key: value for key, (_, value) in settings.items()}
    for key in VIDEO_KEYS:
        if isinstance(overrides.get(key), str):
            overrides[key] = anchor_path(overrides[key], recipe.video_anchor)
    job = f"method {label}, task {task}, seed {seed}"
    try:
        config = resolve_config(preset, task, seed, overrides).to_dict()
    except ConfigError as error:
        location, message = _blame(str(error), settings)
        return _JobProblem(Problem(location or ("methods", method_index), message), job)
    # the size first: a runaway value (e.g. aliases in env.options) would also fill the option check's message
    problem = checks.size_problem(config, settings) or _source_problem(checks, config, settings)
    if problem is not None:
        return _JobProblem(problem, job)
    policy = policy_of(config)
    variables: dict[str, Any] = {
        key: value for key, (location, value) in settings.items() if location[0] == "axes" and reads_setting(policy, key)
    }
    if toggle is not None:
        variables["toggle"] = toggle
    digest = config_hash(config)
    run_dir = f"{recipe.name}/{label}/{task_directory(task)}/seed{seed}-{digest[:8]}"
    return Job(recipe.name, label, preset, task, seed, variables, config, digest, run_dir)


def _source_problem(
    checks: _GridChecks, config: Mapping[str, Any], settings: Mapping[str, tuple[Location, Any]]
) -> Problem | None:
    """A problem with the job's env options or video sources (located where they were set), or None."""
    env = config["env"]
    message = checks.options_problem(env["task"], env["options"])
    if message is not None:
        option_keys = [key for key in settings if key == "env.options" or key.startswith("env.options.")]
        named = [key for key in option_keys if f"'{key.rsplit('.', 1)[-1]}'" in message]
        candidates = named or option_keys
        return Problem(settings[candidates[0]][0] if candidates else (), message)
    for key in VIDEO_KEYS:
        source = env[key.split(".")[1]]
        if not isinstance(source, str):
            continue
        location, written = settings.get(key, ((), source))
        message = checks.video_problem(source, str(written))
        if message is not None:
            return Problem(location, message)
    return None


def _blame(message: str, settings: Mapping[str, tuple[Location, Any]]) -> tuple[Location | None, str]:
    """Where the setting a config error names was written (the longest key it mentions), and the
    message without that key's own prefix, which the location already shows."""
    named = [key for key in settings if key in message]
    if not named:
        return None, message
    key = max(named, key=len)
    return settings[key][0], message.removeprefix(f"{key}: ")
