"""The results root of the commands that read one (``status``, ``clean``, ``table``, ``plot``).

Each takes it as its argument and also as ``--results``, the option ``minco run`` and ``minco
ablate`` spell it with, so that a command line copied from one works for the other.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from minco_cli.commands.messages import print_error
from minco_cli.runner.api import ExitCode

DEFAULT_RESULTS = Path("results")

ResultsArgument = Annotated[Path | None, typer.Argument(
    metavar="results", help="results root written by `minco run` (default: results)", show_default=False)]
ResultsOption = Annotated[Path | None, typer.Option(
    "--results", help="the results root as an option, as `minco run --results` takes it")]


def results_root(argument: Path | None, option: Path | None) -> Path:
    """The root the argument or ``--results`` names (``results`` if neither); two different ones are bad input."""
    if argument is not None and option is not None and argument != option:
        print_error(f"two results roots: {argument} and --results {option}; give one")
        raise typer.Exit(ExitCode.BAD_INPUT)
    return argument or option or DEFAULT_RESULTS
