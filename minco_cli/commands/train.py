"""``minco train``, ``minco presets`` and ``minco config``: one run, and the presets behind it.

torch is imported only by the commands that train or time (``minco --help`` stays fast).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Annotated, Any

import typer
import yaml
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from minco_cli.commands.messages import print_error
from minco_cli.envs.videos import VideoSourceError, check_video_source
from minco_cli.runner.display import eval_text, progress_line, progress_text
from minco_cli.runner.estimate import save_timings
from minco_cli.runner.execute import write_failed_summary
from minco_cli.runner.expand import Job, config_hash
from minco_cli.runner.overrides import CommandLineError, full_task_id, parse_assignments, short_task_name
from minco_cli.runner.recipe import task_directory
from minco_cli.runner.tracking import TrackingSettings, effective_wandb_mode, package_installed, tracked
from minco_cli.trainer.config import ConfigError, RunConfig
from minco_cli.trainer.errors import ConfigMismatchError, TrainingError
from minco_cli.trainer.presets import PRESETS, TABLE_II, resolve_config

__all__ = ["bench_trainer_command", "config_command", "parse_assignments", "presets_command", "train_command"]

console = Console()


def _resolve(method: str | None, task: str | None, seed: int | None, assignments: list[str]) -> RunConfig:
    """The config of METHOD on TASK (``minco`` on ``toy:reach``, seed 0, where not given) with the ``--set`` overrides."""
    config = resolve_config(method or "minco", full_task_id(task or "toy:reach", "--task"), seed or 0,
                            parse_assignments(assignments))
    return _videos_checked(config)


def _stored_config(run_dir: Path) -> RunConfig:
    """The config a run directory was started with, to resume it as it was."""
    from minco_cli.trainer.run import load_run_config  # imports torch; training follows

    return _videos_checked(load_run_config(run_dir))


def _videos_checked(config: RunConfig) -> RunConfig:
    for source in (config.env.videos, config.env.eval_videos):
        if source is not None:
            check_video_source(source)
    return config


def _tracking(wandb: str, tensorboard: bool) -> TrackingSettings:
    """``minco train``'s W&B and TensorBoard options, as a recipe's ``logging`` block would give them."""
    if wandb not in ("off", "offline", "online"):
        raise CommandLineError(f"--wandb must be off, offline or online, got {wandb!r}")
    for wanted, package in ((wandb != "off", "wandb"), (tensorboard, "tensorboard")):
        if wanted and not package_installed(package):
            raise CommandLineError(f'--{package} needs the {package} package: pip install -e ".[{package}]"')
    mode = effective_wandb_mode(wandb)
    if mode != wandb:
        console.print("W&B: no credentials (WANDB_API_KEY or `wandb login`), logging offline into RUN_DIR/wandb/",
                      highlight=False)
    return TrackingSettings(wandb=mode, tensorboard=tensorboard, csv=False)


def _fail(error: Exception, code: int = 2) -> typer.Exit:
    """Print ``error: ...`` on stderr; the exit (2, bad input, unless ``code`` says otherwise) to raise."""
    print_error(str(error))
    return typer.Exit(code)


def train_command(
    task: Annotated[str | None, typer.Option(
        help="task id, e.g. dmc_distracted:walker-walk, or a short name such as reach (see `minco envs list`) "
             "[default: toy:reach]", show_default=False)] = None,
    method: Annotated[str | None, typer.Option(
        help="method preset (see `minco presets`) [default: minco]", show_default=False)] = None,
    seed: Annotated[int | None, typer.Option(help="random seed [default: 0]", show_default=False)] = None,
    run_dir: Annotated[
        Path | None, typer.Option(help="run directory, resumed if it holds a checkpoint (default: "
                                       "results/train/METHOD/TASK/seedS); given alone, it resumes with its own config")
    ] = None,
    set_: Annotated[list[str], typer.Option("--set", help="override a setting, KEY=VALUE (repeatable), e.g. --set kl.a=8e-6")] = [],
    log_every: Annotated[float, typer.Option(
        min=0.0, help="without a terminal: seconds between progress lines")] = 60.0,
    wandb: Annotated[str, typer.Option(help="W&B logging: off, offline or online (needs the wandb package)")] = "off",
    tensorboard: Annotated[bool, typer.Option(help="also write TensorBoard event files to RUN_DIR/tensorboard/")] = False,
) -> None:
    """Train one agent in RUN_DIR (resuming it if it holds a checkpoint) and print its summary.

    ``minco train --run-dir DIR`` with no --method, --task, --seed or --set resumes the run in DIR
    with the config it was started with (its ``config.json``).
    """
    resume_as_is = (run_dir is not None and (run_dir / "config.json").is_file()
                    and not set_ and (method, task, seed) == (None, None, None))
    try:
        config = _stored_config(run_dir) if resume_as_is else _resolve(method, task, seed, set_)
        tracking = _tracking(wandb, tensorboard)
    except (ConfigError, CommandLineError, VideoSourceError) as error:
        raise _fail(error) from None
    directory = run_dir or Path("results") / "train" / config.method / task_directory(config.env.task) / f"seed{config.seed}"
    job = Job(recipe="train", method=config.method, preset=config.method, task=config.env.task, seed=config.seed,
              variables={}, config=config.to_dict(), hash=config_hash(config.to_dict()), run_dir=str(directory))
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tracked(job, tracking, directory):
            summary = train_with_progress(config, directory, log_every)
    except ConfigMismatchError as error:
        raise _fail(ConfigMismatchError(f"{error}, or give `minco train --run-dir {directory}` alone to resume it "
                                        "with its own config"), 2) from None
    except (ConfigError, TrainingError) as error:
        # the directory must not pass for a run: the reports skip it, a retry removes the mark and resumes
        write_failed_summary(directory, job.config, error)
        raise _fail(error, 1 if isinstance(error, TrainingError) else 2) from None
    console.print_json(json.dumps(summary))


def train_with_progress(config: RunConfig, run_dir: Path, log_every_s: float) -> dict[str, Any] | None:
    """Train with a progress bar on a terminal, else a plain progress line every ``log_every_s`` seconds."""
    from minco_cli.trainer.run import train  # imports torch

    label = f"{config.method} {short_task_name(config.env.task)} seed {config.seed}"
    if not console.is_terminal:
        started, last_line = time.monotonic(), time.monotonic()

        def log(progress: dict[str, Any]) -> None:
            nonlocal last_line
            now = time.monotonic()
            if now - last_line >= log_every_s:
                last_line = now
                console.print(escape(progress_line(label, progress, now - started)), highlight=False)

        return train(config, run_dir, progress=log)

    with Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[steps]}"),
        TextColumn("eval {task.fields[eval]}"), TimeRemainingColumn(), console=console,
    ) as bar:
        job = bar.add_task(label, total=config.schedule.total_env_steps, eval="-", steps="")

        def show(progress: dict[str, Any]) -> None:
            bar.update(job, completed=progress["env_step"], eval=eval_text(progress), steps=progress_text(progress))

        return train(config, run_dir, progress=show)


def presets_command() -> None:
    """List the method presets and Table II's per-task (a, b, c)."""
    methods = Table(title="Method presets")
    methods.add_column("method")
    methods.add_column("what it is")
    for name, (description, _) in PRESETS.items():
        methods.add_row(name, description)
    console.print(methods)
    table_ii = Table(title="Table II: beta = min(10^(a t - b), c), t = agent step")
    for column in ("task", "a", "b", "c"):
        table_ii.add_column(column)
    for task, (a, b, c) in TABLE_II.items():
        table_ii.add_row(task, f"{a:g}", f"{b:g}", f"{c:g}")
    console.print(table_ii)


def config_command(
    method: Annotated[str, typer.Argument(help="method preset")],
    task: Annotated[str, typer.Argument(help="task id")],
    seed: Annotated[int, typer.Option(help="random seed")] = 0,
    set_: Annotated[list[str], typer.Option("--set", help="override a setting, KEY=VALUE (repeatable)")] = [],
) -> None:
    """Print the fully resolved config of METHOD on TASK as YAML."""
    try:
        config = resolve_config(method, full_task_id(task, "TASK"), seed, parse_assignments(set_))
    except (ConfigError, CommandLineError) as error:
        raise _fail(error) from None
    typer.echo(yaml.safe_dump(config.to_dict(), sort_keys=False))


def bench_trainer_command(
    methods: Annotated[list[str], typer.Option("--method", help="methods to time (repeatable)")] = ["minco", "dreamer", "repo"],
    batch_size: Annotated[int, typer.Option(help="sequences per batch (paper: 50)")] = 50,
    sequence_length: Annotated[int, typer.Option(help="steps per sequence (paper: 50)")] = 50,
    steps: Annotated[int, typer.Option(min=1, help="timed gradient steps per method, after one warm-up")] = 3,
    device: Annotated[str, typer.Option(help="auto, cpu or cuda")] = "auto",
    precision: Annotated[
        list[str], typer.Option("--precision", help="fp32, bf16 or auto (repeatable: one row per method and precision)")
    ] = ["fp32"],
    against: Annotated[
        Path | None,
        typer.Option(
            help="a checkout of the authors' repository (github.com/ShiguangSun/minco): time their MInCo and this "
            "project's --method presets side by side, one gradient step each in turn, batch 50 x 50"
        ),
    ] = None,
    allocators: Annotated[
        list[str],
        typer.Option("--allocator", help="with --against: system, glibc-tuned, tcmalloc (repeatable; default: all available)"),
    ] = [],
    rounds: Annotated[int, typer.Option(min=1, help="with --against: interleaved rounds (the median is reported)")] = 5,
    threads: Annotated[int, typer.Option(min=1, help="with --against: torch threads of every trainer")] = 2,
) -> None:
    """Seconds per gradient step and per action, each step's time over this machine's floor, and hours per 1M steps, by method."""
    from minco_cli.trainer.bench import time_trainer  # imports torch
    from minco_cli.trainer.bench_floor import MatmulRateSampler
    from minco_cli.trainer.run import resolve_device

    if device not in ("auto", "cpu", "cuda"):
        raise _fail(CommandLineError(f"--device must be auto, cpu or cuda, got {device!r}"))
    unknown = [method for method in methods if method not in PRESETS]
    if unknown:
        raise _fail(CommandLineError(f"--method {unknown[0]}: not a preset; presets: {', '.join(PRESETS)}"))
    bad_precision = [value for value in precision if value not in ("fp32", "bf16", "auto")]
    if bad_precision:
        raise _fail(CommandLineError(f"--precision {bad_precision[0]}: must be fp32, bf16 or auto"))
    if against is not None:
        _bench_against(against, methods, precision, allocators, rounds, threads, device)
        return
    try:
        sampler = MatmulRateSampler(str(resolve_device(device)), precision)
        timings = time_trainer(methods, batch_size, sequence_length, steps, device, precisions=precision, on_round=sampler.sample)
    except ConfigError as error:
        raise _fail(error) from None
    rates = sampler.rates()
    reference = timings[0].seconds_per_gradient_step
    table = Table(title=f"Trainer speed, batch {batch_size} x {sequence_length}, {rates.machine}")
    columns = ("method", "precision", "s / step", f"x {timings[0].method} {timings[0].precision}", "GFLOP / step", "x floor**",
               "ms / action", "hours / 1M*")
    for column in columns:
        table.add_column(column, justify="right")
    for timing in timings:
        table.add_row(
            timing.method,
            timing.precision,
            f"{timing.seconds_per_gradient_step:.3f}",
            f"{timing.seconds_per_gradient_step / reference:.2f}",
            f"{timing.gflop_per_gradient_step:,.1f}",
            f"{timing.seconds_per_gradient_step / rates.floor_seconds(timing.gflop_per_gradient_step, timing.precision):.2f}",
            f"{1000 * timing.seconds_per_action:.1f}",
            f"{timing.hours_per_million_env_steps():.1f}",
        )
    console.print(table)
    console.print("* 1M environment steps: 100,000 gradient steps + 500,000 actions; environment stepping and rendering not "
                  "included (see `minco bench envs`)")
    console.print(f"** the step's seconds over its floor, the time its matmul and convolution GFLOP take at this machine's matmul "
                  f"rate, sampled after every round: {rates.summary}", highlight=False)
    saved = save_timings([dataclasses.asdict(timing) for timing in timings])
    console.print(f"saved to {saved}: `minco run --dry-run` estimates compute from it", highlight=False)


def _bench_against(path: Path, methods: list[str], precisions: list[str], allocators: list[str], rounds: int, threads: int, device: str) -> None:
    from minco_cli.allocator import ALLOCATORS, find_tcmalloc
    from minco_cli.commands.bench_against import bench_against
    from minco_cli.trainer.bench_against import BenchError, check_authors_checkout

    chosen = allocators or [name for name in ALLOCATORS if name != "tcmalloc" or find_tcmalloc() is not None]
    unknown = [name for name in chosen if name not in ALLOCATORS]
    if unknown:
        raise _fail(CommandLineError(f"--allocator {unknown[0]}: must be one of {', '.join(ALLOCATORS)}"))
    if "tcmalloc" in chosen and find_tcmalloc() is None:
        raise _fail(CommandLineError("--allocator tcmalloc: no libtcmalloc_minimal.so.4 found (apt-get install libtcmalloc-minimal4)"))
    from minco_cli.trainer.run import resolve_device

    try:
        check_authors_checkout(path.expanduser())
        torch_device = resolve_device(device)
        bench_against(path.expanduser(), methods, precisions, chosen, rounds, threads, torch_device.type)
    except (BenchError, ConfigError) as error:
        raise _fail(error) from None
