"""Fixtures every test gets."""

import os

import pytest

# rich fixes a console's width when the console is built if COLUMNS is set (pytest-xdist's workers and
# some shells export it), and the CLI builds its consoles at import: unset it before a test imports
# the CLI, so that each test's CliRunner(env={"COLUMNS": ...}) decides the width.
os.environ.pop("COLUMNS", None)


@pytest.fixture(autouse=True)
def private_timing_cache(tmp_path_factory, monkeypatch):
    """Keep what ``minco bench trainer`` saves in a fresh folder, never in the user's ``~/.cache/minco``
    (a test that benches a 2 x 4 batch would otherwise replace the timings ``minco run --dry-run`` reads)."""
    monkeypatch.setenv("MINCO_CACHE_DIR", str(tmp_path_factory.mktemp("minco-cache")))
