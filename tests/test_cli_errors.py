"""Bad input to the commands (``train``, ``config``, ``envs show``, the benches, ranges of every command's counts): one error, exit 2."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import typer
from typer.testing import CliRunner

from minco_cli.cli import app as minco_app
from minco_cli.commands import envs as env_commands
from minco_cli.commands import train as train_commands

app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
app.command("train")(train_commands.train_command)
app.command("config")(train_commands.config_command)
app.add_typer(env_commands.app, name="envs")
bench = typer.Typer()
bench.command("trainer")(train_commands.bench_trainer_command)
app.add_typer(bench, name="bench")

cli = CliRunner(env={"COLUMNS": "400"})


def _assert_bad_input(args: list[str], message: str) -> None:
    outcome = cli.invoke(app, args)
    assert outcome.exit_code == 2, outcome.output
    assert outcome.output.startswith(f"error: {message}"), outcome.output
    assert "Traceback" not in outcome.output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["envs", "show", "dmc_distracted:walker-wlak"], "unknown task id 'dmc_distracted:walker-wlak'. Did you mean: dmc_distracted:walker-walk"),
        (["envs", "show", "walker-walk"], "TASK walker-walk: ambiguous, it is the short name of dmc:walker-walk, dmc_distracted:walker-walk"),
        (["envs", "show", "dmc_distracted:walker-walk", "--protocol", "segmentaton"], "env option 'protocol' of suite 'dmc_distracted' must be one of"),
        (["envs", "show", "dmc_distracted:walker-walk", "--videos", "no/such/clips"], "no videos at no/such/clips: no such"),
        (["train", "--set", "env.videos=no/such/clips"], "no videos at no/such/clips: no such file or directory"),
        (["train", "--set", "env.videos=no/such/*.mp4"], "video glob 'no/such/*.mp4' matches no files"),
        (["train", "--task", "rech"], "--task rech: unknown task; did you mean toy:reach?"),
        # a dm-control task that `minco envs list` does not list: a short name cannot say which suite
        (["train", "--task", "finger-spin"], "--task finger-spin: not a listed task, so give its suite: "
                                             "dmc:finger-spin or dmc_distracted:finger-spin"),
        (["config", "minco", "cartpole-balance"], "TASK cartpole-balance: not a listed task, so give its suite: "
                                                  "dmc:cartpole-balance or dmc_distracted:cartpole-balance"),
        (["train", "--set", "kl.aa=1"], "--set kl.aa=1: unknown setting 'kl.aa'; did you mean kl.a"),
        (["config", "minco", "reach", "--set", "c=1"], "--set c=1: unknown setting 'c'; did you mean kl.c?"),
        (["bench", "trainer", "--device", "gpu"], "--device must be auto, cpu or cuda, got 'gpu'"),
        (["envs", "show", "reach", "--out", "frames.txt"], "--out frames.txt: write a .png or .jpg or .jpeg file"),
    ],
)
def test_bad_input_is_one_error_line_and_exit_2(args: list[str], message: str) -> None:
    _assert_bad_input(args, message)


def test_an_empty_video_folder_is_named(tmp_path: Path) -> None:
    _assert_bad_input(["train", "--set", f"env.videos={tmp_path}"], f"video directory '{tmp_path}' holds no video files")


def test_an_error_longer_than_the_console_stays_on_one_line(tmp_path: Path) -> None:
    """Rich wraps at 80 columns where output is not a terminal; the error line must not be broken there."""
    videos = tmp_path / ("clips-" + "x" * 100)
    videos.mkdir()
    outcome = CliRunner().invoke(app, ["train", "--set", f"env.videos={videos}"])
    assert outcome.exit_code == 2
    first_line = outcome.output.splitlines()[0]
    assert first_line.startswith(f"error: video directory '{videos}' holds no video files (looked for .avi"), outcome.output


def test_bench_trainer_on_cuda_without_cuda() -> None:
    torch = pytest.importorskip("torch")
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    _assert_bad_input(["bench", "trainer", "--device", "cuda", "--method", "repo", "--steps", "1"],
                      "device=cuda but torch sees no CUDA device")


def test_config_takes_short_task_names() -> None:
    outcome = cli.invoke(app, ["config", "dreamer", "reach", "--set", "kl.a=8e-5"])
    assert outcome.exit_code == 0, outcome.output
    assert "task: toy:reach" in outcome.output and "a: 8.0e-05" in outcome.output


def test_train_without_a_terminal_logs_plain_progress_lines(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import minco_cli.trainer.run as trainer_run

    def fake_train(config: Any, run_dir: Path, *, progress: Any) -> dict[str, Any]:
        progress({"phase": "prefill", "prefill_env_step": 500, "prefill_env_steps": 1000, "env_step": 0,
                  "total_env_steps": 4000, "last_eval_return": None})
        progress({"phase": "train", "env_step": 2000, "total_env_steps": 4000, "last_eval_return": 12.5})
        return {"status": "done"}

    monkeypatch.setattr(trainer_run, "train", fake_train)
    outcome = cli.invoke(app, ["train", "--task", "reach", "--method", "dreamer", "--run-dir", str(tmp_path),
                               "--log-every", "0"])
    assert outcome.exit_code == 0, outcome.output
    lines = outcome.output.splitlines()
    assert lines[0].startswith("dreamer reach seed 0: prefill 500/1,000 steps, eval -, ")
    assert lines[1].startswith("dreamer reach seed 0: 2,000/4,000 steps, eval 12.5, ")


def test_train_writes_tensorboard_events_when_asked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    import minco_cli.trainer.run as trainer_run

    def fake_train(config: Any, run_dir: Path, *, progress: Any) -> dict[str, Any]:
        (run_dir / "metrics.jsonl").write_text(json.dumps({"kind": "eval", "env_step": 40, "eval_return": 3.5}) + "\n")
        return {"status": "done"}

    monkeypatch.setattr(trainer_run, "train", fake_train)
    outcome = cli.invoke(app, ["train", "--task", "reach", "--run-dir", str(tmp_path), "--tensorboard"])
    assert outcome.exit_code == 0, outcome.output
    events = EventAccumulator(str(tmp_path / "tensorboard"))
    events.Reload()
    assert [(scalar.step, scalar.value) for scalar in events.Scalars("eval/eval_return")] == [(40, 3.5)]
    bad = cli.invoke(app, ["train", "--task", "reach", "--wandb", "yes"])
    assert bad.exit_code == 2 and bad.output.startswith("error: --wandb must be off, offline or online, got 'yes'")


@pytest.mark.parametrize(
    "args",
    [
        ["bench", "trainer", "--steps", "0"],
        ["bench", "envs", "--frames", "0"],
        ["envs", "show", "reach", "--seed", "-1"],
        ["run", "quickstart", "--dry-run", "--limit", "-1"],
        ["plot", ".", "--kind", "probe", "--seed", "-1"],
    ],
)
def test_a_count_or_seed_below_its_range_is_refused_before_anything_runs(args: list[str]) -> None:
    outcome = cli.invoke(minco_app, args)
    assert outcome.exit_code == 2, outcome.output
    assert f"Invalid value for '{args[-2]}'" in outcome.output and "Traceback" not in outcome.output
