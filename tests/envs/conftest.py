"""Shared fixtures of the environment tests: the real natural clips beside the repository."""

from __future__ import annotations

from pathlib import Path

import pytest

VIDEOS_DIR = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "videos"


@pytest.fixture(scope="session")
def video_dirs() -> dict[str, Path]:
    """``train`` and ``eval`` clip directories; the test is skipped when they are absent."""
    dirs = {split: VIDEOS_DIR / split for split in ("train", "eval")}
    missing = [str(path) for path in dirs.values() if not any(path.glob("*.mp4"))]
    if missing:
        pytest.skip(f"natural test clips not found at {', '.join(missing)} (shared/data/videos beside the repo)")
    return dirs
