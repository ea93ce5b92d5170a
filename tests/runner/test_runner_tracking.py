"""Metrics export, optional W&B (with a fake ``wandb`` module), no credentials, provenance."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from runner_helpers import run_in_process, toy_recipe

from minco_cli.runner.api import ExitCode
from minco_cli.runner.provenance import collect_provenance
from minco_cli.runner.tracking import MetricsTail, effective_wandb_mode, export_csv

FAKE_WANDB = '''
import json, os
_LOG = os.environ["FAKE_WANDB_LOG"]

def _record(entry):
    with open(_LOG, "a") as handle:
        handle.write(json.dumps(entry) + "\\n")

class _Run:
    def log(self, values, step):
        _record({"log": values, "step": step})

    def finish(self):
        _record({"finish": True})

def init(**kwargs):
    _record({"init": {key: value for key, value in kwargs.items() if key != "config"}})
    return _Run()
'''


def test_metrics_tail_waits_for_complete_lines(tmp_path: Path) -> None:
    metrics = tmp_path / "metrics.jsonl"
    metrics.write_text('{"kind": "train", "env_step": 1}\n{"kind": "ev')
    tail = MetricsTail(metrics)
    assert tail.new_records() == [{"kind": "train", "env_step": 1}]
    with metrics.open("a") as handle:
        handle.write('al", "env_step": 2, "eval_returns": [1, 2]}\n')
    assert tail.new_records() == [{"kind": "eval", "env_step": 2, "eval_returns": [1, 2]}]
    assert export_csv(tmp_path).read_text().splitlines() == [
        "kind,env_step,eval_returns", "train,1,", 'eval,2,"[1, 2]"']


def test_online_without_an_api_key_is_offline(monkeypatch) -> None:
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    assert effective_wandb_mode("online") == "offline"
    monkeypatch.setenv("WANDB_API_KEY", "x")
    assert effective_wandb_mode("online") == "online"


@pytest.mark.parametrize("api_key", [None, "secret-key-0123456789"])
def test_wandb_runs_are_grouped_and_no_credential_is_written(api_key, write_recipe, tmp_path: Path, monkeypatch) -> None:
    fake = tmp_path / "fake_modules"
    (fake / "wandb").mkdir(parents=True)
    (fake / "wandb" / "__init__.py").write_text(FAKE_WANDB)
    monkeypatch.syspath_prepend(str(fake))
    monkeypatch.setenv("PYTHONPATH", str(fake))
    log = tmp_path / "wandb_calls.jsonl"
    monkeypatch.setenv("FAKE_WANDB_LOG", str(log))
    if api_key:
        monkeypatch.setenv("WANDB_API_KEY", api_key)
    else:
        monkeypatch.delenv("WANDB_API_KEY", raising=False)
    recipe = write_recipe(toy_recipe(name="grouped", seeds=1, extra="logging: {wandb: online, project: p}\n"))
    results = tmp_path / "results"
    assert run_in_process(recipe, results, "counting_job").exit_code == ExitCode.OK
    calls = [json.loads(line) for line in log.read_text().splitlines()]
    inits = [call["init"] for call in calls if "init" in call]
    assert {(i["group"], i["job_type"], i["name"], i["mode"]) for i in inits} == {
        ("grouped", method, "toy:reach-seed0", "online" if api_key else "offline") for method in ("minco", "dreamer")}
    assert any(call.get("log", {}).get("eval/eval_return") == 0.0 for call in calls)
    if api_key:
        for path in results.rglob("*"):
            if path.is_file():
                assert api_key not in path.read_bytes().decode(errors="replace"), path


def test_provenance_records_version_commit_packages_and_argv() -> None:
    provenance = collect_provenance(["minco", "run", "quickstart"])
    assert provenance["argv"] == ["minco", "run", "quickstart"]
    assert provenance["packages"]["torch"] and provenance["packages"]["numpy"]
    commit = provenance["git"]["commit"]
    assert commit is None or re.fullmatch(r"[0-9a-f]{40}", commit)
    assert "env" not in json.dumps(provenance).lower().replace("environment", "")
