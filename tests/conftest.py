"""Fixtures every test gets."""

import pytest


@pytest.fixture(autouse=True)
def private_timing_cache(tmp_path_factory, monkeypatch):
    """Keep what ``minco bench trainer`` saves in a fresh folder, never in the user's ``~/.cache/minco``
    (a test that benches a 2 x 4 batch would otherwise replace the timings ``minco run --dry-run`` reads)."""
    monkeypatch.setenv("MINCO_CACHE_DIR", str(tmp_path_factory.mktemp("minco-cache")))
