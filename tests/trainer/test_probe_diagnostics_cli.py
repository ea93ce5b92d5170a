"""Probe reconstructions from a checkpoint, the gradient diagnostic, and the trainer's CLI."""

import json

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from minco_cli.cli import app
from minco_cli.runner.estimate import CACHE_FILE
from minco_cli.trainer.config import ConfigError
from minco_cli.trainer.diagnostics import encoder_gradient_cosine
from minco_cli.trainer.probe import probe_reconstructions
from minco_cli.trainer.run import train


def test_gradient_cosine_by_hand():
    weight = torch.nn.Parameter(torch.tensor([1.0, 2.0]))
    kl_term = (weight * torch.tensor([1.0, 0.0])).sum()
    aligned = (weight * torch.tensor([2.0, 0.0])).sum()
    opposed = (weight * torch.tensor([-1.0, 0.0])).sum()
    orthogonal = (weight * torch.tensor([0.0, 3.0])).sum()
    assert encoder_gradient_cosine(kl_term, aligned, [weight]) == pytest.approx(1.0)
    assert encoder_gradient_cosine(kl_term, opposed, [weight]) == pytest.approx(-1.0)
    assert encoder_gradient_cosine(kl_term, orthogonal, [weight]) == pytest.approx(0.0)
    assert encoder_gradient_cosine(kl_term, (weight * 0.0).sum(), [weight]) is None  # undefined angle


def test_probe_reconstructions_come_from_the_checkpoint(tiny_config, tmp_path):
    with pytest.raises(ConfigError, match="not a run directory"):
        probe_reconstructions(tmp_path / "nothing", 4)
    train(tiny_config("repo"), tmp_path, stop_at_env_step=40)
    originals, reconstructions = probe_reconstructions(tmp_path, 5)
    assert originals.shape == reconstructions.shape == (5, 3, 64, 64)
    assert originals.dtype == reconstructions.dtype == np.uint8
    assert not np.array_equal(originals, reconstructions)


def test_cli_train_config_and_presets(tmp_path, tiny_overrides):
    runner = CliRunner()
    sets = [arg for key, value in tiny_overrides.items() for arg in ("--set", f"{key}={json.dumps(value)}")]
    result = runner.invoke(app, ["train", "--method", "dreamer", "--run-dir", str(tmp_path / "run"), *sets])
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["status"] == "done"

    result = runner.invoke(app, ["config", "minco", "dmc_distracted:walker-walk", "--set", "kl.c=0.2"])
    assert result.exit_code == 0 and "c: 0.2" in result.output and "representation: simsiam" in result.output

    result = runner.invoke(app, ["presets"])
    assert result.exit_code == 0 and "minco-no-tvd" in result.output and "walker-run" in result.output


def test_cli_train_given_only_a_run_directory_resumes_it_with_its_own_config(tiny_config, tmp_path):
    config = tiny_config("dreamer")
    run_dir = tmp_path / "run"
    train(config, run_dir, stop_at_env_step=40)  # stopped part-way: checkpoint, no summary
    started_with = (run_dir / "config.json").read_text()
    assert not (run_dir / "summary.json").exists()
    runner = CliRunner()
    other = runner.invoke(app, ["train", "--run-dir", str(run_dir), "--seed", "0"])  # minco, the default method
    assert other.exit_code == 2
    assert "differs in: " in other.output and "alone to resume it with its own config" in " ".join(other.output.split())
    resumed = runner.invoke(app, ["train", "--run-dir", str(run_dir)])
    assert resumed.exit_code == 0, resumed.output
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "done" and summary["env_steps"] == config.schedule.total_env_steps
    assert (run_dir / "config.json").read_text() == started_with
    (run_dir / "config.json").write_text('{"kl": {"a": "x"}}')
    broken = runner.invoke(app, ["train", "--run-dir", str(run_dir)])
    assert broken.exit_code == 2 and "config.json: kl.a: Input should be a valid number" in " ".join(broken.output.split())


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["config", "minco", "toy:reach", "--set", "kl.aa=1"], "did you mean kl.a"),
        (["config", "minco", "dmc:walker-wlk"], "walker-walk"),
        (["config", "minko", "toy:reach"], "Did you mean minco"),
        (["train", "--set", "novalue"], "KEY=VALUE"),
    ],
)
def test_cli_bad_input_exits_2_with_the_setting_named(args, message):
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2
    assert message in " ".join(result.output.split())


def test_bench_trainer_projects_hours_and_prints_a_row_per_method():
    from minco_cli.trainer.bench import TrainerTiming

    timing = TrainerTiming("minco", 50, 50, seconds_per_gradient_step=1.0, seconds_per_action=0.0072, device="cpu",
                           gflop_per_gradient_step=100.0)
    # 100,000 gradient steps + 500,000 actions
    assert timing.hours_per_million_env_steps() == pytest.approx((100_000 * 1.0 + 500_000 * 0.0072) / 3600)
    result = CliRunner().invoke(
        app, ["bench", "trainer", "--method", "repo", "--method", "dreamer", "--batch-size", "2", "--sequence-length", "4", "--steps", "1"]
    )
    assert result.exit_code == 0, result.output
    assert "repo" in result.output and "dreamer" in result.output and "x repo" in result.output


def test_bench_trainer_times_each_precision_asked_for(tmp_path, monkeypatch):
    monkeypatch.setenv("MINCO_CACHE_DIR", str(tmp_path))
    result = CliRunner().invoke(
        app, ["bench", "trainer", "--method", "repo", "--precision", "fp32", "--precision", "bf16", "--batch-size", "2",
              "--sequence-length", "4", "--steps", "1"]
    )
    assert result.exit_code == 0, result.output
    assert "bf16" in result.output
    output = " ".join(result.output.split())
    assert "over its floor" in output and "float32" in output and "GFLOP/s" in output
    saved = json.loads((tmp_path / CACHE_FILE).read_text())
    assert sorted(entry["precision"] for entry in saved) == ["bf16", "fp32"]
    # both precisions count the same networks' work
    assert saved[0]["gflop_per_gradient_step"] == pytest.approx(saved[1]["gflop_per_gradient_step"]) and saved[0]["gflop_per_gradient_step"] > 0


def test_bench_trainer_times_methods_in_turn_one_step_at_a_time(monkeypatch):
    from minco_cli.trainer import bench
    from minco_cli.trainer.agent import Agent

    calls: list[int] = []
    train_step = Agent.train_step

    def recorded(agent, *args, **kwargs):
        calls.append(id(agent))
        return train_step(agent, *args, **kwargs)

    monkeypatch.setattr(Agent, "train_step", recorded)
    timings = bench.time_trainer(["repo", "dreamer"], batch_size=2, sequence_length=4, steps=2, device="cpu", action_dim=2)
    assert [timing.method for timing in timings] == ["repo", "dreamer"]
    first, second = calls[0], calls[1]
    assert first != second
    # one warm-up step each, then the timed steps alternate
    assert calls == [first, second, first, second, first, second]
    assert all(timing.seconds_per_gradient_step > 0 and timing.seconds_per_action > 0 for timing in timings)
