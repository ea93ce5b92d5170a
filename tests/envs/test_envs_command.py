"""``minco envs list|show`` and ``bench_envs`` (timing values are never asserted)."""

from __future__ import annotations

from pathlib import Path

import cv2
from rich.console import Console
from typer.testing import CliRunner

from minco_cli.commands.envs import app, bench_envs


def test_list_prints_every_suite() -> None:
    result = CliRunner().invoke(app, ["list"])
    assert result.exit_code == 0
    for task_id in ("dmc:walker-walk", "dmc_distracted:cheetah-run", "maniskill:PushCube", "toy:reach"):
        assert task_id in result.output


def test_show_writes_distracted_and_clean_rows(tmp_path: Path, video_dirs: dict[str, Path]) -> None:
    out = tmp_path / "frames.png"
    args = ["show", "dmc:walker-walk", "--out", str(out), "--videos", str(video_dirs["train"]), "--steps", "3", "--protocol", "segmentation"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    image = cv2.imread(str(out))
    assert image.shape == (2 * 64 * 2, 3 * 64 * 2, 3)
    assert (image[:128] != image[128:]).any()


def test_bench_reports_every_path_with_identical_faithful_frames() -> None:
    results = bench_envs(frames=3, include_maniskill=False, console=Console(file=open("/dev/null", "w")))
    by_path = {(row.label, row.path): row for row in results}
    assert by_path[("dmc", "faithful")].mean_abs_diff == 0.0
    assert by_path[("dmc_distracted segmentation", "faithful")].mean_abs_diff == 0.0
    assert by_path[("dmc", "fast_render")].mean_abs_diff > 0.0
