"""``minco clean``: the replay and checkpoints of finished runs go, everything else stays."""

from __future__ import annotations

import json
from pathlib import Path

from cli_app import app
from typer.testing import CliRunner

cli = CliRunner(env={"COLUMNS": "400"})


def _run(root: Path, name: str, *, done: bool) -> Path:
    run_dir = root / "exp" / "minco" / "toy_reach" / name
    for part in ("replay", "checkpoint"):
        (run_dir / part).mkdir(parents=True)
        (run_dir / part / "data.bin").write_bytes(b"x" * 10_000)
    (run_dir / "config.json").write_text("{}")
    (run_dir / "metrics.jsonl").write_text('{"kind": "eval"}\n')
    if done:
        (run_dir / "summary.json").write_text(json.dumps({"status": "done"}))
    return run_dir


def test_clean_removes_only_what_was_asked_of_finished_runs(tmp_path: Path) -> None:
    finished, unfinished = _run(tmp_path, "seed0-aaaa", done=True), _run(tmp_path, "seed1-bbbb", done=False)
    dry = cli.invoke(app, ["clean", str(tmp_path), "--replay", "--dry-run"])
    assert dry.exit_code == 0, dry.output
    assert "1 directory of finished runs, would free" in dry.output and (finished / "replay").exists()
    assert "1 unfinished run(s) left alone" in dry.output
    done = cli.invoke(app, ["clean", str(tmp_path), "--replay"])
    assert done.exit_code == 0 and "1 directory of finished runs, freed" in done.output
    assert not (finished / "replay").exists() and (finished / "checkpoint").exists()
    assert (finished / "metrics.jsonl").exists() and (unfinished / "replay").exists()
    both = cli.invoke(app, ["clean", "--results", str(tmp_path), "--replay", "--checkpoints"])
    assert both.exit_code == 0 and "1 directory of finished runs" in both.output
    assert sorted(path.name for path in finished.iterdir()) == ["config.json", "metrics.jsonl", "summary.json"]
    assert (unfinished / "checkpoint").exists()


def test_clean_never_deletes_through_a_link(tmp_path: Path) -> None:
    finished = _run(tmp_path / "results", "seed0-aaaa", done=True)
    elsewhere = tmp_path / "elsewhere"
    (finished / "replay").rename(elsewhere)
    (finished / "replay").symlink_to(elsewhere)
    assert cli.invoke(app, ["clean", str(tmp_path / "results"), "--replay"]).exit_code == 0
    assert (elsewhere / "data.bin").exists()


def test_clean_needs_to_be_told_what_to_delete(tmp_path: Path) -> None:
    outcome = cli.invoke(app, ["clean", str(tmp_path)])
    assert outcome.exit_code == 2 and "say what to delete: --replay and/or --checkpoints" in outcome.output
    missing = cli.invoke(app, ["clean", str(tmp_path / "nothing"), "--replay"])
    assert missing.exit_code == 2 and "no results root at" in missing.output
    two = cli.invoke(app, ["clean", str(tmp_path), "--results", str(tmp_path / "nothing"), "--replay"])
    assert two.exit_code == 2 and "two results roots" in two.output
