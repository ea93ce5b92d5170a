"""``minco bench loop``: an agent step of the training loop split into policy, physics, render and replay write.

torch is imported only when the command runs (``minco --help`` stays fast).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.table import Table

from minco_cli.commands.messages import print_error
from minco_cli.envs import UnknownTaskError
from minco_cli.envs.options import EnvOptionError
from minco_cli.envs.videos import VideoSourceError, check_video_source
from minco_cli.runner.overrides import CommandLineError, full_task_id, parse_assignments
from minco_cli.trainer.config import ConfigError

if TYPE_CHECKING:
    from minco_cli.trainer.bench_loop import LoopReport

console = Console()


def parse_batch(text: str) -> tuple[int, int]:
    """``16x32`` -> (16, 32): sequences per batch and steps per sequence."""
    size, sep, length = text.lower().partition("x")
    if not sep or not size.strip().isdigit() or not length.strip().isdigit() or int(size) < 1 or int(length) < 1:
        raise CommandLineError(f"--batch {text}: write BATCHxLENGTH, e.g. 16x32")
    return int(size), int(length)


def bench_loop_command(
    tasks: Annotated[
        list[str], typer.Option("--task", help="task to step (repeatable); dmc suites run faithful and fast_render")
    ] = ["dmc:cartpole-balance", "dmc_distracted:cartpole-balance"],
    videos: Annotated[
        str | None, typer.Option(help="video dir or glob for dmc_distracted, protocol repo (default: procedural)")
    ] = None,
    method: Annotated[str, typer.Option(help="method preset whose agent acts and trains")] = "minco",
    set_: Annotated[list[str], typer.Option("--set", help="override a setting, KEY=VALUE (repeatable)")] = [],
    steps: Annotated[int, typer.Option(min=1, help="timed agent steps per case, after 5 warm-up steps")] = 200,
    batches: Annotated[
        list[str], typer.Option("--batch", help="replay batch BATCHxLENGTH to sample (repeatable); the first is also trained")
    ] = ["16x32", "50x50"],
    replay_rows: Annotated[int, typer.Option(min=1, help="rows of the replay that batches are sampled from")] = 5_000,
    threads: Annotated[int | None, typer.Option(min=1, help="torch threads (default: torch's)")] = None,
    prefetch_steps: Annotated[
        int, typer.Option(min=1, help="gradient steps per round when timing replay.prefetch (4 rounds each way)")
    ] = 3,
) -> None:
    """Milliseconds per agent step in policy, physics, render and replay write, and what an asynchronous loop could hide."""
    from minco_cli.trainer.bench_loop import loop_cases, time_loop  # imports torch

    try:
        full_tasks = [full_task_id(task, "--task") for task in tasks]
        if videos is not None:
            check_video_source(videos)
        report = time_loop(
            loop_cases(full_tasks, videos),
            method=method,
            overrides=parse_assignments(set_),
            steps=steps,
            batches=[parse_batch(batch) for batch in batches],
            replay_rows=replay_rows,
            threads=threads,
            prefetch_steps=prefetch_steps,
        )
    except (CommandLineError, UnknownTaskError, EnvOptionError, VideoSourceError, ConfigError, ValueError) as error:
        print_error(str(error))
        raise typer.Exit(2) from None
    console.print(loop_table(report, method))
    console.print(async_table(report))
    prefetch = report.prefetch
    console.print(
        f"replay.prefetch, measured: {prefetch.seconds_in_turn:.3f} s per sample + gradient step at {prefetch.batch_size} x "
        f"{prefetch.sequence_length} with each batch sampled in turn, {prefetch.seconds_ahead:.3f} s with the next one "
        f"sampled ahead ({prefetch.speedup:.3f}x; median of {prefetch.rounds} rounds of {prefetch.steps_per_round} steps each way, taking turns)",
        highlight=False,
    )
    console.print(
        f"{os.cpu_count()} CPU cores, {report.threads} torch threads: overlapping work only pays where a core would "
        "otherwise idle, and at most the share shown.",
        highlight=False,
    )


def loop_table(report: LoopReport, method: str) -> Table:
    """ms per agent step of each part, with its share of the step's total, per case."""
    from minco_cli.trainer.bench_loop import PARTS

    steps = report.loops[0].steps
    table = Table(title=f"Environment loop, ms per agent step (share), {method} policy, {steps} steps per case, "
                        f"torch threads {report.threads}, {report.device}")
    columns = ("case", *PARTS, "other", "total ms", "agent steps/s")
    for column in columns:
        table.add_column(column, justify="left" if column == "case" else "right")
    for loop in report.loops:
        cells = [f"{loop.ms_per_step(part):.2f} ({loop.ms_per_step(part) / loop.ms_per_step_total:.0%})" for part in (*PARTS, "other")]
        table.add_row(loop.label, *cells, f"{loop.ms_per_step_total:.2f}", f"{loop.steps_per_second:.0f}")
    return table


def async_table(report: LoopReport) -> Table:
    """The asynchronous-loop candidates: the work each would move aside, next to what it would overlap."""
    measured = report.sampling[0]
    step = measured.seconds_per_gradient_step
    schedule = report.loops[0].schedule
    table = Table(
        title="Asynchronous loop candidates: the most each could hide",
        caption=(
            f"training round: {schedule.train_steps} gradient steps at {measured.batch_size} x {measured.sequence_length} "
            f"+ the agent steps of {schedule.train_every_env_steps} env steps; eval: {schedule.eval_episodes} episode(s) "
            f"every {schedule.eval_every_env_steps} env steps; replay of {report.replay_rows} rows (memmap)"
        ),
    )
    for column in ("candidate", "work moved aside", "next to", "share it could hide"):
        table.add_column(column, justify="left" if column == "candidate" else "right")
    for sampling in report.sampling:
        origin = "measured" if sampling.gradient_step_measured else "scaled by frames"
        table.add_row(
            f"next batch {sampling.batch_size} x {sampling.sequence_length} while a step trains",
            f"sample {1000 * sampling.seconds_per_sample:.1f} ms",
            f"gradient step {sampling.seconds_per_gradient_step:.2f} s ({origin})",
            f"{sampling.overlap_share:.2%}",
        )
    for loop in report.loops:
        round_seconds = f"training round {loop.training_round_seconds(step):.1f} s"
        table.add_row(
            f"eval in a second process, {loop.label}",
            f"episode {loop.eval_episode_seconds():.1f} s, {loop.eval_seconds_per_round():.2f} s per round",
            round_seconds,
            f"{loop.eval_share(step):.2%}",
        )
        table.add_row(
            f"render in its own process, {loop.label}",
            f"render {loop.render_seconds_per_round():.2f} s per round",
            round_seconds,
            f"{loop.render_share(step):.2%}",
        )
    return table
