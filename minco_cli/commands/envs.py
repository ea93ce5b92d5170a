"""``minco envs list|show`` and ``minco bench envs``: see what the agent sees, and how fast.

``bench_envs`` renders the same states three ways per suite at 64x64 (dm-control's own
``physics.render``, this project's faithful reused camera, and ``fast_render``), interleaved in
one run so the machine's load affects all alike, and reports frames per second, the ratio to the
default path and the mean absolute pixel difference against the default path's frames.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import cv2
import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from minco_cli.commands.messages import print_error
from minco_cli.envs import EnvSettings, UnknownTaskError, list_tasks, make_env, parse_task_id
from minco_cli.envs.options import EnvOptionError
from minco_cli.envs.videos import VideoSourceError, check_video_source
from minco_cli.runner.overrides import CommandLineError, full_task_id

app = typer.Typer(help="Environments: list task ids, look at their frames.", no_args_is_help=True)

SHOW_SCALE = 2
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


@app.command("list")
def list_command() -> None:
    """Print every task id, grouped by suite."""
    console = Console()
    by_suite: dict[str, list[str]] = {}
    for task_id in list_tasks():
        suite, _, task = task_id.partition(":")
        by_suite.setdefault(suite, []).append(task)
    for suite, tasks in by_suite.items():
        console.print(f"[bold]{suite}[/bold]: " + ", ".join(f"{suite}:{task}" for task in tasks))
    console.print("dmc and dmc_distracted also accept any dm-control task as domain-task, e.g. dmc:finger-spin.")


@app.command("show")
def show_command(
    task: Annotated[str, typer.Argument(help="task id, e.g. dmc_distracted:walker-walk, or a short name such as reach")],
    out: Annotated[Path, typer.Option("--out", help="PNG file to write")] = Path("frames.png"),
    videos: Annotated[str | None, typer.Option("--videos", help="directory or glob of videos")] = None,
    protocol: Annotated[str | None, typer.Option("--protocol", help="repo|segmentation (DMC), composite|repo (ManiSkill)")] = None,
    steps: Annotated[int, typer.Option("--steps", min=1, help="frames in the strip")] = 8,
    seed: Annotated[int, typer.Option("--seed", min=0, help="seed of the episode shown")] = 0,
) -> None:
    """Write a strip of frames from a random policy: distracted on top, undistracted below."""
    options = {"protocol": protocol} if protocol else {}
    try:
        if out.suffix.lower() not in IMAGE_SUFFIXES:
            raise CommandLineError(f"--out {out}: write a {' or '.join(IMAGE_SUFFIXES)} file")
        task_id = full_task_id(task, "TASK")
        if videos is not None:
            check_video_source(videos)
        strip = frame_strip(task_id, videos=videos, options=options, steps=steps, seed=seed)
    except (CommandLineError, UnknownTaskError, EnvOptionError, VideoSourceError) as error:
        print_error(str(error))
        raise typer.Exit(2) from None
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), strip[..., ::-1])
    Console().print(f"wrote {out} ({strip.shape[1]}x{strip.shape[0]})")


def frame_strip(task: str, *, videos: str | None, options: dict[str, Any], steps: int, seed: int) -> np.ndarray:
    """RGB image (H, W, 3): one row per view (distracted, undistracted), one column per agent step."""
    suite, name = parse_task_id(task)
    # A standard DMC id is shown with its distracted twin, so both rows exist.
    task_id = f"dmc_distracted:{name}" if suite == "dmc" else task
    env = make_env(EnvSettings(task=task_id, videos=videos, options=options), seed=seed)
    rng = np.random.default_rng(seed)
    rows: list[list[np.ndarray]] = [[], []]
    env.reset(seed=seed)
    for _ in range(steps):
        observation, *_ = env.step(rng.uniform(-1, 1, env.action_dim))
        rows[0].append(observation)
        undistracted = getattr(env.env, "render_undistracted", None)
        if undistracted is not None:
            rows[1].append(undistracted())
    env.close()
    image = np.concatenate([np.concatenate(row, axis=2) for row in rows if row], axis=1)
    return image.transpose(1, 2, 0).repeat(SHOW_SCALE, axis=0).repeat(SHOW_SCALE, axis=1)


@dataclass(frozen=True)
class BenchCase:
    """One suite configuration measured by ``bench_envs``."""

    label: str
    task: str
    options: dict[str, Any]
    videos: str | None = None


@dataclass(frozen=True)
class BenchResult:
    label: str
    path: str
    fps: float
    ratio: float
    mean_abs_diff: float


DMC_RENDER_PATHS: dict[str, dict[str, bool]] = {
    "dm-control default": {"dm_control_render": True},
    "faithful": {},
    "fast_render": {"fast_render": True},
}


def default_bench_cases(videos: str | None) -> list[BenchCase]:
    """Standard DMC, both Distracted DMC protocols (walker-walk) and ManiSkill PushCube."""
    return [
        BenchCase("dmc", "dmc:walker-walk", {}),
        BenchCase("dmc_distracted repo", "dmc_distracted:walker-walk", {"protocol": "repo"}, videos),
        BenchCase("dmc_distracted segmentation", "dmc_distracted:walker-walk", {"protocol": "segmentation"}, videos),
        BenchCase("maniskill", "maniskill:PushCube", {}, videos),
    ]


def _render_paths(case: BenchCase) -> dict[str, dict[str, Any]]:
    if case.task.startswith("maniskill:"):
        return {"ManiSkill sensor render": {}}
    return DMC_RENDER_PATHS


def _bench_case(case: BenchCase, frames: int, image_size: int, seed: int) -> list[BenchResult]:
    paths = _render_paths(case)
    envs = {
        path: make_env(EnvSettings(task=case.task, image_size=image_size, videos=case.videos, options={**case.options, **extra}), seed=seed)
        for path, extra in paths.items()
    }
    for env in envs.values():
        env.reset(seed=seed)
    reference_path = next(iter(paths))
    action_dim = envs[reference_path].action_dim
    rng = np.random.default_rng(seed)
    seconds = dict.fromkeys(paths, 0.0)
    diffs = dict.fromkeys(paths, 0.0)
    for _ in range(frames):
        action = rng.uniform(-1, 1, action_dim)
        rendered = {}
        for path, env in envs.items():
            env.env.step(action)  # the same state in every env: the video and physics advance alike
            start = time.perf_counter()
            rendered[path] = env.env.render()
            seconds[path] += time.perf_counter() - start
        for path in paths:
            diffs[path] += float(np.abs(rendered[path].astype(np.int16) - rendered[reference_path]).mean())
    for env in envs.values():
        env.close()
    reference_fps = frames / seconds[reference_path]
    return [
        BenchResult(case.label, path, frames / seconds[path], frames / seconds[path] / reference_fps, diffs[path] / frames)
        for path in paths
    ]


def bench_envs(
    *,
    frames: int = 200,
    image_size: int = 64,
    videos: str | None = None,
    seed: int = 0,
    include_maniskill: bool = True,
    console: Console | None = None,
) -> list[BenchResult]:
    """Measure render frames per second per suite and path, print a rich table, return the rows.

    Rendering only is timed (not physics), on identical states; pixel differences are against the
    first path of each suite (dm-control's default render for the MuJoCo suites). ManiSkill is
    skipped with a note when it cannot be imported or started.
    """
    console = console or Console()
    results: list[BenchResult] = []
    for case in default_bench_cases(videos):
        if case.task.startswith("maniskill:") and not include_maniskill:
            continue
        try:
            results.extend(_bench_case(case, frames, image_size, seed))
        except (ImportError, RuntimeError) as error:
            console.print(f"[yellow]skipped {case.label}: {error}[/yellow]")
    console.print(_results_table(results, frames, image_size))
    return results


def _results_table(results: list[BenchResult], frames: int, image_size: int) -> Table:
    table = Table(title=f"Environment render speed, {image_size}x{image_size}, {frames} frames per path")
    for column in ("suite", "render path", "frames/s", "x default", "mean |diff| vs default"):
        table.add_column(column, justify="left" if column in ("suite", "render path") else "right")
    for row in results:
        table.add_row(row.label, row.path, f"{row.fps:.0f}", f"{row.ratio:.2f}", f"{row.mean_abs_diff:.3f}")
    return table
