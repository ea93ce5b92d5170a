"""``scripts/published_curves.py``: the steps at which published runs reach a check's mark, and their
returns near given steps, read from score files laid out as danijar/dreamerv3 publishes them."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest
from script_modules import load_script

published_curves = load_script("published_curves")


def _write_scores(folder: Path, method: str, runs: list[dict]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    with gzip.open(folder / f"dmc_vision-{method}.json.gz", "wt") as stream:
        json.dump([{"method": method, **run} for run in runs], stream)


@pytest.fixture
def checkout(tmp_path: Path) -> Path:
    """A checkout whose scores/ holds two methods on one task: one reaches the mark, one run never does."""
    scores = tmp_path / "scores"
    _write_scores(scores, "fast", [
        {"task": "dmc_cartpole_balance", "seed": 0, "xs": [0, 10_000, 20_000, 30_000], "ys": [300, 400, 600, 900]},
        {"task": "dmc_cartpole_balance", "seed": 1, "xs": [0, 10_000, 20_000, 30_000], "ys": [320, 560, 500, 950]},
    ])
    _write_scores(scores, "slow", [
        {"task": "dmc_cartpole_balance", "seed": 0, "xs": [8_000, 9_000, 21_000], "ys": [200, 300, 700]},
        {"task": "dmc_cartpole_balance", "seed": 1, "xs": [8_000, 9_000, 21_000], "ys": [250, 350, 400]},
    ])
    (scores / "dmc_proprio-fast.json.gz").write_bytes(b"not read: another suite")
    return tmp_path


def test_first_reaching_and_return_near_read_the_logged_points(checkout: Path) -> None:
    curves = published_curves.load_curves(published_curves.scores_folder(checkout))
    by_key = {(curve.method, curve.seed): curve for curve in curves}
    assert {curve.task for curve in curves} == {"cartpole_balance"}
    assert published_curves.first_reaching(by_key["fast", 0], 536.9) == 20_000
    assert published_curves.first_reaching(by_key["fast", 1], 536.9) == 10_000  # the first, not the last, crossing
    assert published_curves.first_reaching(by_key["slow", 1], 536.9) is None
    # within 25 % of 10,000 steps: the slow runs' points at 8,000 and 9,000, not the one at 21,000
    assert published_curves.return_near(by_key["slow", 0], 10_000) == pytest.approx(250.0)
    assert published_curves.return_near(by_key["fast", 0], 50_000) is None


def test_task_table_gives_each_methods_spread_crossing_and_misses(checkout: Path) -> None:
    curves = published_curves.load_curves(checkout / "scores")
    rows = published_curves.task_table(curves, "cartpole_balance", 536.9, (10_000, 20_000))
    assert rows[0] == ("| method | runs | logged from | return at 10,000 | return at 20,000 "
                       "| first step >= 536.9: median (range) | never |")
    assert rows[2] == "| fast | 2 | 0 | 480 ± 80 | 550 ± 50 | 15,000 (10,000 - 20,000) | 0 |"
    assert rows[3] == "| slow | 2 | 8,000 | 275 ± 25 | 550 ± 150 | 21,000 (21,000 - 21,000) | 1 |"


def test_main_prints_the_tables_and_names_what_is_wrong(checkout: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert published_curves.main([str(checkout), "--mark", "dmc_cartpole_balance=536.9", "--at", "20000"]) == 0
    assert "| fast | 2 | 0 | 550 ± 50 | 15,000 (10,000 - 20,000) | 0 |" in capsys.readouterr().out

    assert published_curves.main([str(checkout), "--mark", "cartpole_balance=536.9", "--mark", "walker_walk=67.4"]) == 2
    printed = capsys.readouterr()
    assert "no task 'walker_walk' in the score files; they have cartpole_balance" in printed.err
    assert printed.out == ""  # no table before the error

    empty = tmp_path / "empty"
    empty.mkdir()
    assert published_curves.main([str(empty)]) == 2
    assert "give a checkout of danijar/dreamerv3" in capsys.readouterr().err

    with pytest.raises(SystemExit) as stopped:
        published_curves.main([str(checkout), "--mark", "cartpole_balance"])
    assert stopped.value.code == 2
    assert "give TASK=RETURN" in capsys.readouterr().err
