"""The ``minco`` command line: a thin layer over the Python API (each command lives in ``commands/``)."""

from __future__ import annotations

import os

import typer

# MuJoCo renders headless through EGL unless the user chose another backend.
os.environ.setdefault("MUJOCO_GL", "egl")

from importlib.metadata import PackageNotFoundError, version  # noqa: E402
from typing import Annotated  # noqa: E402

from minco_cli.commands import bench_loop as bench_loop_commands  # noqa: E402
from minco_cli.commands import envs as env_commands  # noqa: E402
from minco_cli.commands import reports as report_commands  # noqa: E402
from minco_cli.commands import run as run_commands  # noqa: E402
from minco_cli.commands import train as train_commands  # noqa: E402

app = typer.Typer(
    name="minco",
    help="Reproduce and extend MInCo: train, run recipe grids, and report paper-style tables and plots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)
bench_app = typer.Typer(help="Benchmarks, printed as tables with ratios measured side by side.", no_args_is_help=True)

app.command("run")(run_commands.run_command)
app.command("ablate")(run_commands.ablate_command)
app.command("status")(run_commands.status_command)
app.command("clean")(run_commands.clean_command)
app.command("table")(report_commands.table_command)
app.command("plot")(report_commands.plot_command)
app.command("train")(train_commands.train_command)
app.command("presets")(train_commands.presets_command)
app.command("config")(train_commands.config_command)
app.add_typer(env_commands.app, name="envs")
app.add_typer(bench_app, name="bench")


def package_version() -> str:
    """The installed ``minco-cli`` version (``unknown`` when run from a checkout that is not installed)."""
    try:
        return version("minco-cli")
    except PackageNotFoundError:
        return "unknown"


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"minco {package_version()}")
        raise typer.Exit()


@app.callback()
def main_options(
    show_version: Annotated[
        bool, typer.Option("--version", callback=_print_version, is_eager=True, help="print the version and exit")
    ] = False,
) -> None:
    """Reproduce and extend MInCo: train, run recipe grids, and report paper-style tables and plots."""


bench_app.command("runner")(run_commands.bench_runner_command)
bench_app.command("trainer")(train_commands.bench_trainer_command)
bench_app.command("loop")(bench_loop_commands.bench_loop_command)


@bench_app.command("envs")
def bench_envs_command(
    frames: Annotated[int, typer.Option(min=1, help="frames rendered per suite and render path")] = 200,
    videos: Annotated[str | None, typer.Option(help="video dir or glob for the distracted suite (default: procedural)")] = None,
    maniskill: Annotated[bool, typer.Option(help="include ManiSkill (needs SAPIEN and a Vulkan driver)")] = True,
) -> None:
    """Frames per second of each suite at 64x64: dm-control's default render, the faithful path, fast_render."""
    env_commands.bench_envs(frames=frames, videos=videos, include_maniskill=maniskill)


if __name__ == "__main__":
    app()  # no allocator restart here: `python -m minco_cli` (or `minco`) makes it
