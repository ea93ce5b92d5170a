"""The README's CLI reference rows of ``minco table``, ``minco plot`` and ``minco bench loop`` list every option the commands take."""

from __future__ import annotations

import re

import pytest
import typer

from minco_cli.cli import app
from minco_cli.runner.paths import REPO_ROOT


def _reference_row(command: str) -> str:
    """The README's CLI reference table row of ``minco COMMAND``."""
    rows = [line for line in (REPO_ROOT / "README.md").read_text().splitlines()
            if line.startswith(f"| `minco {command} ")]
    assert len(rows) == 1, f"one CLI reference row for minco {command}, found {len(rows)}"
    return rows[0]


@pytest.mark.parametrize("command", ["table", "plot", "bench loop"])
def test_the_cli_reference_row_names_every_option(command: str) -> None:
    documented = set(re.findall(r"--[a-z][a-z-]*", _reference_row(command)))
    click_command = typer.main.get_command(app)
    for name in command.split():
        click_command = click_command.commands[name]  # type: ignore[attr-defined]
    missing = []
    for parameter in click_command.params:
        names = [name for name in (*parameter.opts, *parameter.secondary_opts) if name.startswith("--")]
        if names and "--help" not in names and not documented.intersection(names):
            missing.append(names[0])
    assert not missing, f"the README row of minco {command} lacks {missing}"
