"""The real trainer through the queue, on the toy task with a tiny budget."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
from rich.console import Console

from minco_cli.runner.api import ExitCode, RunOptions, run_recipe, status_rows

trainer = pytest.importorskip("minco_cli.trainer.run")

TINY = """
name: tiny
methods: [minco]
tasks: [toy:reach]
seeds: [0]
budget:
  total_env_steps: 40
  prefill_env_steps: 40
  train_every_env_steps: 20
  train_steps: 1
  batch_size: 2
  sequence_length: 8
  eval_every_env_steps: 40
  eval_episodes: 1
  checkpoint_every_env_steps: 40
overrides:
  env.time_limit: 20
  # small networks (the trainer tests' tiny sizes): these tests are about the runner
  network.cnn_depth: 8
  network.embedding_size: 256
  network.belief_size: 16
  network.state_size: 4
  network.hidden_size: 16
resources: {workers: 1, max_attempts: 1}
"""


@pytest.mark.skipif(not hasattr(trainer, "train"), reason="the trainer has no train() yet")
def test_the_real_trainer_runs_through_the_queue(write_recipe, tmp_path: Path) -> None:
    results = tmp_path / "results"
    recipe = write_recipe(TINY)
    result = run_recipe(recipe, RunOptions(results=results, live=False), Console(file=io.StringIO()))
    (row,) = status_rows(results)
    run_dir = results / row.run_dir
    assert result.exit_code == ExitCode.OK, (run_dir / "log.txt").read_text()
    assert json.loads((run_dir / "summary.json").read_text())["status"] == "done"
    config = json.loads((run_dir / "config.json").read_text())
    assert config["env"]["task"] == "toy:reach" and config["schedule"]["total_env_steps"] == 40
    assert (run_dir / "metrics.csv").exists() and (run_dir / "job.json").exists()
    again = run_recipe(recipe, RunOptions(results=results, live=False), Console(file=io.StringIO()))
    assert again.enqueued.done == [row.hash]


@pytest.mark.skipif(not hasattr(trainer, "train"), reason="the trainer has no train() yet")
def test_recipe_to_table_and_plots_end_to_end(write_recipe, tmp_path: Path) -> None:
    """What `make quickstart` does, on the toy task: run the grid, then the table and the figures."""
    from minco_cli.reports import PlotKind, TableFormat, plot_report, render_text, table_report

    results = tmp_path / "results"
    two_methods = TINY.replace("methods: [minco]", "methods: [minco, dreamer]").replace("seeds: [0]", "seeds: [0, 1]")
    two_methods = two_methods.replace("resources: {workers: 1, max_attempts: 1}", "resources: {workers: 2, max_attempts: 1}")
    result = run_recipe(write_recipe(two_methods), RunOptions(results=results, live=False), Console(file=io.StringIO()))
    assert result.exit_code == ExitCode.OK
    markdown = render_text(table_report(results, bootstrap_reps=200).tables, TableFormat.markdown)
    reach_row = next(line for line in markdown.splitlines() if line.startswith("| reach"))
    assert reach_row.count("(2)") == 2  # both methods, two seeds each
    curves = plot_report(results, PlotKind.curves, tmp_path / "plots")
    probe = plot_report(results, PlotKind.probe, tmp_path / "plots", frames=4)
    written = {path.suffix for path in curves.outcome.paths + probe.outcome.paths}
    assert {".png", ".pdf", ".gif"} <= written


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(trainer, "train"), reason="the trainer has no train() yet")
def test_fig5_methods_log_the_gradient_cosine_and_the_conflict_figure_draws_them(write_recipe, tmp_path: Path) -> None:
    """ablations/fig5_conflict.yaml's methods through the real trainer on the toy task, then Fig. 5."""
    import yaml

    from minco_cli.reports import PlotKind, plot_report
    from minco_cli.runner.paths import REPO_ROOT

    methods = yaml.safe_load((REPO_ROOT / "ablations" / "fig5_conflict.yaml").read_text())["methods"]
    recipe = TINY.replace("methods: [minco]", f"methods: [{', '.join(methods)}]").replace(
        "  env.time_limit: 20\n", "  env.time_limit: 24\n  diagnostics.grad_cosine_every: 1\n"
    ).replace("sequence_length: 8", "sequence_length: 12")  # iso-dream decodes its background from 10 frames
    results = tmp_path / "results"
    result = run_recipe(write_recipe(recipe), RunOptions(results=results, live=False), Console(file=io.StringIO()))
    assert result.exit_code == ExitCode.OK
    outcome = plot_report(results, PlotKind.conflict, tmp_path / "plots").outcome
    assert [path.name for path in outcome.paths if path.suffix == ".png"] == ["conflict.png"]
    # at a tiny budget the KL stays under free nats for the methods with free nats on every KL term
    # (Dreamer, TIA, Iso-Dream): the note says so; MInCo's and Denoised MDP's bars are drawn
    silent = {note.split(":")[0].removeprefix("no grad_cosine from ") for note in outcome.notes}
    assert silent == {"dreamer", "tia", "iso-dream"}, outcome.notes
    assert all("free nats" in note for note in outcome.notes), outcome.notes
