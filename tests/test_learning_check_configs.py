"""``scripts/learning_check.py``: every check and every method's own reductions resolve to a valid
config that carries them (a misspelt key or a value the preset rejects fails here, not 30 minutes
into a learning run)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from script_modules import load_script

from minco_cli.trainer.bench_floor import counted_gflop
from minco_cli.trainer.config import RunConfig
from minco_cli.trainer.presets import preset_names, resolve_config

learning_check = load_script("learning_check")


def _dotted(config: RunConfig, key: str) -> Any:
    value: Any = config.settings_tree()
    for part in key.split("."):
        value = value[part]
    return value


@pytest.mark.parametrize("method", sorted(learning_check.TOY_METHOD_OVERRIDES))
def test_each_methods_toy_reductions_land_in_its_config(method: str) -> None:
    assert method in preset_names()
    check = learning_check.CHECKS["toy"]
    method_overrides = learning_check.TOY_METHOD_OVERRIDES[method]
    config = resolve_config(method, check.task, 0, {**check.overrides, **method_overrides})
    for key, value in method_overrides.items():
        assert _dotted(config, key) == value, key
    # the check's own settings stay unless the method names them
    for key, value in check.overrides.items():
        if key not in method_overrides:
            assert _dotted(config, key) == value, key


@pytest.mark.parametrize("name", sorted(learning_check.CHECKS))
def test_each_check_resolves_for_its_method(name: str) -> None:
    check = learning_check.CHECKS[name]
    config = resolve_config(check.method, check.task, 0, check.overrides)
    assert config.method == check.method
    assert config.schedule.total_env_steps == check.overrides["schedule.total_env_steps"]


def test_the_random_return_is_printed_before_training_and_a_miss_exits_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The dmc check trains for up to 40 minutes: its baseline must be on screen before that."""
    printed_before_training: list[str] = []

    def fake_training(config: RunConfig, run_dir: Path, log_every_s: float) -> dict[str, Any]:
        printed_before_training.append(capsys.readouterr().out)
        (run_dir / "metrics.jsonl").write_text('{"kind": "eval", "env_step": 0, "eval_return": 40.0, "eval_returns": [40.0]}\n')
        return {"env_steps": 0}

    monkeypatch.setattr(learning_check, "reexec_with_preferred_allocator", lambda: None)
    monkeypatch.setattr(learning_check, "random_policy_returns", lambda config, episodes, seed: [40.0, 42.0] * 10)
    monkeypatch.setattr(learning_check, "train_with_progress", fake_training)
    monkeypatch.setattr(sys, "argv", ["learning_check.py", "--check", "toy", "--run-dir", str(tmp_path)])
    assert learning_check.main() == 1  # 40.0 is not above 41 + 10
    assert printed_before_training[0].startswith("random policy return: 41.0 +- 1.0 (20 episodes")
    assert "GFLOP of matrix work" in printed_before_training[0]
    assert "NOT LEARNED: not above 51.0" in capsys.readouterr().out


def test_the_arithmetic_line_says_when_the_clock_will_end_training(monkeypatch: pytest.MonkeyPatch) -> None:
    overrides = {"network.cnn_depth": 8, "network.embedding_size": 256, "network.hidden_size": 16, "network.belief_size": 16,
                 "schedule.batch_size": 2, "schedule.sequence_length": 4, "schedule.total_env_steps": 1_000,
                 "schedule.train_every_env_steps": 100, "schedule.train_steps": 3, "schedule.eval_every_env_steps": 500,
                 "schedule.checkpoint_every_env_steps": 500, "threads": 1}
    config = resolve_config("minco", "toy:reach", 0, overrides)
    counted: list[float] = []

    def count(call: Callable[[], object]) -> float:  # the real count, kept for the expected minutes
        counted.append(counted_gflop(call))
        return counted[-1]

    monkeypatch.setattr(learning_check, "counted_gflop", count)
    monkeypatch.setattr(learning_check, "matmul_gflop_per_second", lambda device: 1.0)
    line = learning_check.arithmetic_line(config)
    # 1,000 / 100 rounds of 3 steps = 30 steps of the counted work at 1 GFLOP/s
    assert f"need at least {30 * counted[0] / 60:.0f} min" in line and "the 30 gradient steps" in line
    assert "clock" not in line  # no wall-clock budget set
    timed = resolve_config("minco", "toy:reach", 0, {**overrides, "schedule.wall_clock_budget_minutes": 0.001})
    assert "the clock, not the step budget, is likely to end training" in learning_check.arithmetic_line(timed)
