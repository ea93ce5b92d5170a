"""The ``minco`` command line: a thin layer over the Python API (each command lives in ``commands/``)."""

from __future__ import annotations

import os

import typer

# MuJoCo renders headless through EGL unless the user chose another backend.
os.environ.setdefault("MUJOCO_GL", "egl")

from minco_cli.commands import train as train_commands  # noqa: E402

app = typer.Typer(
    name="minco",
    help="Reproduce and extend MInCo: train, run recipe grids, and report paper-style tables and plots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks, printed as tables with ratios measured side by side.", no_args_is_help=True)

app.command("train")(train_commands.train_command)
app.command("presets")(train_commands.presets_command)
app.command("config")(train_commands.config_command)
app.add_typer(bench_app, name="bench")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
