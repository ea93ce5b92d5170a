"""Fixtures for the report tests: results roots fabricated per docs/results-format.md."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from reports_fabricate import FakeRun, constant_runs, write_runs


@pytest.fixture
def paper_grid(tmp_path: Path) -> Path:
    """Both DMC suites, the paper's three methods, known finals; an ablation and a sweep."""
    root = tmp_path / "results"
    runs: list[FakeRun] = []
    for suite in ("dmc", "dmc_distracted"):
        runs += constant_runs("minco", f"{suite}:walker-walk", [900, 920, 940])
        runs += constant_runs("dreamer", f"{suite}:walker-walk", [500, 600])
        runs += constant_runs("repo", f"{suite}:walker-walk", [850, 870, 890])
        runs += constant_runs("minco", f"{suite}:cheetah-run", [700, 800])
        runs += constant_runs("repo", f"{suite}:cheetah-run", [810, 830])
    runs += constant_runs("minco-no-inv", "dmc_distracted:walker-walk", [800, 850])
    runs += constant_runs("minco-no-tvd", "dmc_distracted:walker-walk", [600, 650])
    sweep = {"schedule": "tvd", "a": 8e-6, "b": 5.0, "c": 0.15}
    runs += constant_runs("minco", "dmc_distracted:walker-walk", [400], kl=sweep)
    write_runs(root, runs)
    return root
