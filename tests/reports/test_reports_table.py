"""Table values, bolding, seed counts, missing cells, paper columns, ablation and Table II."""

from __future__ import annotations

from pathlib import Path

import pytest
from reports_fabricate import TEST_REPS, FakeRun, constant_runs, write_runs

from minco_cli.reports import FinalSpec, final_value, load_results, table_report
from minco_cli.reports.grid import GridTable, StatCell, TextCell


def _table(tables: list[GridTable], name: str) -> GridTable:
    (table,) = [table for table in tables if table.name == name]
    return table


def _cell(table: GridTable, row: str, group: str, column: str) -> object:
    positions = [(g.label, c) for g in table.groups for c in g.columns]
    cells = dict(table.rows)[row]
    return cells[positions.index((group, column))]


def test_final_value_definitions(tmp_path: Path) -> None:
    write_runs(tmp_path, [FakeRun("minco", "dmc:walker-walk", 0, [10, 20, 30, 40, 50])])
    (run,) = load_results(tmp_path).runs
    assert final_value(run, FinalSpec()).value == pytest.approx(40.0)  # mean of the last 3
    assert final_value(run, FinalSpec(last_k=1)).value == 50.0
    assert final_value(run, FinalSpec(at_step=25_000)).value == 30.0  # nearest eval before 25k
    assert final_value(run, FinalSpec(at_step=20_000)).env_step == 20_000
    assert final_value(run, FinalSpec(at_step=25_000, last_k=2)).value == 25.0
    assert final_value(run, FinalSpec(last_k=10)).value == 30.0  # fewer evals than k: all of them
    assert final_value(run, FinalSpec(at_step=-1)) is None


def test_main_table_values_seeds_and_bold(paper_grid: Path) -> None:
    tables = table_report(paper_grid, bootstrap_reps=TEST_REPS).tables
    main = _table(tables, "main-dmc")
    assert [group.label for group in main.groups] == [
        "Standard DMC",
        "Distracted DMC",
        "Paper: Standard DMC",
        "Paper: Distracted DMC",
    ]
    assert main.groups[0].columns == ("dreamer", "repo", "minco")
    # The 8e-6 sweep run is not averaged into minco's walker-walk cell: the cell is split.
    # The variant with the most seeds keeps the method's name; the other is named by what differs.
    assert main.groups[1].columns == ("dreamer", "repo", "minco", "minco [kl.a=8e-06]")
    assert [label for label, _ in main.rows] == ["walker-walk", "cheetah-run"]

    minco = _cell(main, "walker-walk", "Distracted DMC", "minco")
    assert isinstance(minco, StatCell)
    assert (minco.mean, minco.std, minco.seeds, minco.best) == (920.0, pytest.approx(20.0), 3, True)
    sweep = _cell(main, "walker-walk", "Distracted DMC", "minco [kl.a=8e-06]")
    assert (sweep.mean, sweep.seeds, sweep.best) == (400.0, 1, False)
    assert _cell(main, "walker-walk", "Standard DMC", "minco").mean == 920.0
    dreamer = _cell(main, "walker-walk", "Distracted DMC", "dreamer")
    assert (dreamer.mean, dreamer.seeds, dreamer.best) == (550.0, 2, False)
    # Bolding is per suite: repo wins cheetah-run in both suites.
    assert _cell(main, "cheetah-run", "Standard DMC", "repo").best
    assert not _cell(main, "cheetah-run", "Standard DMC", "minco").best
    assert (
        "minco on dmc_distracted:walker-walk: runs differ in kl.a; reported as 2 separate variants, not pooled "
        "(minco = minco [kl.a=8e-05])" in main.notes
    )


def test_missing_cells_and_partial_marker(tmp_path: Path) -> None:
    runs = constant_runs("minco", "dmc_distracted:walker-walk", [900])
    runs += constant_runs("dreamer", "dmc_distracted:cheetah-run", [300])
    runs.append(FakeRun("minco", "dmc_distracted:cheetah-run", 0, [100.0, 200.0], finished=False))
    write_runs(tmp_path, runs)
    main = _table(table_report(tmp_path, include_paper=False, bootstrap_reps=TEST_REPS).tables, "main-dmc")
    assert [group.label for group in main.groups] == ["Distracted DMC"]
    assert _cell(main, "walker-walk", "Distracted DMC", "dreamer") is None
    partial = _cell(main, "cheetah-run", "Distracted DMC", "minco")
    assert partial.partial and partial.mean == 150.0 and partial.std is None
    assert any("summary.json" in note for note in main.notes)


def test_paper_reference_columns(paper_grid: Path) -> None:
    main = _table(table_report(paper_grid, bootstrap_reps=TEST_REPS).tables, "main-dmc")
    repo = _cell(main, "cheetah-run", "Paper: Standard DMC", "repo")
    assert (repo.mean, repo.approximate, repo.best, repo.seeds) == (840.0, True, True, None)
    distracted = _cell(main, "walker-walk", "Paper: Distracted DMC", "minco")
    assert (distracted.mean, distracted.approximate, distracted.best) == (957.0, False, True)


def test_ablation_table(paper_grid: Path) -> None:
    ablation = _table(table_report(paper_grid, bootstrap_reps=TEST_REPS).tables, "ablation-minco")
    assert ablation.groups[0].columns == ("minco", "minco [kl.a=8e-06]", "minco-no-inv", "minco-no-tvd")
    (row,) = ablation.rows
    assert row[0] == "dmc_distracted:walker-walk"
    means = [cell.mean for cell in row[1]]
    assert means == [920.0, 400.0, 825.0, 625.0]
    assert [cell.best for cell in row[1]] == [True, False, False, False]


def test_hparams_table_reads_configs_and_compares_with_table2(paper_grid: Path) -> None:
    hparams = _table(table_report(paper_grid, bootstrap_reps=TEST_REPS).tables, "hparams")
    rows = [
        (label, [cell.text if isinstance(cell, TextCell) else cell for cell in cells]) for label, cells in hparams.rows
    ]
    walker = [cells for label, cells in rows if label == "dmc_distracted:walker-walk"]
    assert [cells[:3] for cells in walker] == [["8e-05", "5", "0.15"], ["8e-06", "5", "0.15"]]
    assert [cells[-1] for cells in walker] == ["yes", "no"]
    cheetah = dict(rows)["dmc:cheetah-run"]
    assert cheetah[5:8] == ["8e-05", "5", "0.007"] and cheetah[-1] == "no"


def test_the_random_preset_is_a_column_of_the_main_table_but_not_a_row_of_table2(tmp_path: Path) -> None:
    write_runs(tmp_path, constant_runs("minco", "dmc_distracted:cartpole-balance", [600.0, 620.0]))
    write_runs(tmp_path, constant_runs("random", "dmc_distracted:cartpole-balance", [300.0, 320.0],
                                       kl={"schedule": "tvd", "a": 8e-5, "b": 4.0, "c": 0.0025},
                                       settings={"behavior.policy": "uniform_random"}))
    tables = table_report(tmp_path, include_paper=False, bootstrap_reps=TEST_REPS).tables
    main = _table(tables, "main-dmc")
    assert [column for group in main.groups for column in group.columns][-2:] == ["minco", "random"]
    assert _cell(main, "cartpole-balance", "Distracted DMC", "random").mean == pytest.approx(310.0)
    hparams = _table(tables, "hparams")
    assert len(hparams.rows) == 1  # minco's (a, b, c) only, not the ones the random runs carry


def test_aggregate_tables_per_suite(paper_grid: Path) -> None:
    tables = table_report(paper_grid, bootstrap_reps=TEST_REPS).tables
    assert [table.name for table in tables if table.name.startswith("aggregate")] == [
        "aggregate-dmc",
        "aggregate-dmc_distracted",
    ]
    aggregate = _table(tables, "aggregate-dmc")
    assert aggregate.groups[0].columns == (
        "IQM",
        "median",
        "mean",
        "optimality gap",
        "P(minco > row)",
        "tasks",
        "runs",
    )
    rows = dict(aggregate.rows)
    iqm, median, mean, gap, improvement, tasks, runs = rows["minco"]
    # minco on standard DMC: walker 0.90/0.92/0.94, cheetah 0.70/0.80 -> task means 0.92 and 0.75.
    assert mean.point == pytest.approx(0.835) and median.point == pytest.approx(0.835)
    assert gap.point == pytest.approx(1 - 0.835)
    assert iqm.low <= iqm.point <= iqm.high
    assert improvement is None and tasks.text == "2" and runs.text == "5"
    # dreamer ran walker-walk only (0.5, 0.6), below every minco run: P(minco > dreamer) = 1.
    assert rows["dreamer"][4].point == pytest.approx(1.0)
    # repo on walker-walk 0.85/0.87/0.89 vs minco 0.90-0.94 (1); cheetah 0.81/0.83 vs 0.70/0.80 (0).
    assert rows["repo"][4].point == pytest.approx(0.5)
    assert any("fewer than 3 seeds" in note and "dreamer: 2" in note for note in aggregate.notes)


def test_at_step_changes_the_cells(paper_grid: Path) -> None:
    main = _table(table_report(paper_grid, FinalSpec(at_step=10_000), bootstrap_reps=TEST_REPS).tables, "main-dmc")
    # constant_runs' second eval (10k) is half the final value.
    assert _cell(main, "walker-walk", "Standard DMC", "minco").mean == pytest.approx(460.0)
    assert any("at or before env step 10,000" in note for note in main.notes)
