"""``scripts/learning_check.py``: every check and every method's own reductions resolve to a valid
config that carries them (a misspelt key or a value the preset rejects fails here, not 30 minutes
into a learning run)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from minco_cli.trainer.config import RunConfig
from minco_cli.trainer.presets import preset_names, resolve_config

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "learning_check.py"


def _load_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("learning_check", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up while being built
    spec.loader.exec_module(module)
    return module


learning_check = _load_script()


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
