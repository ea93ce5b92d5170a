"""Fixtures of the runner tests."""

from __future__ import annotations

import textwrap
from collections.abc import Callable
from pathlib import Path

import pytest


@pytest.fixture
def write_recipe(tmp_path: Path) -> Callable[..., Path]:
    """``write_recipe(text, name="r")`` writes ``tmp_path/<name>.yaml`` (dedented) and returns its path."""

    def write(text: str, name: str = "r") -> Path:
        path = tmp_path / f"{name}.yaml"
        path.write_text(textwrap.dedent(text).lstrip())
        return path

    return write

