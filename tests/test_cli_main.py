"""The top-level ``minco`` command: version, short help, and a ``--help`` and a dry run that do not load torch."""

from __future__ import annotations

import subprocess
import sys
from importlib.metadata import version

from typer.testing import CliRunner

from minco_cli.cli import app

cli = CliRunner()


def test_version_prints_the_package_version() -> None:
    outcome = cli.invoke(app, ["--version"])
    assert outcome.exit_code == 0
    assert outcome.output.strip() == f"minco {version('minco-cli')}"


def test_short_help_works_for_the_app_and_its_commands() -> None:
    top = cli.invoke(app, ["-h"])
    assert top.exit_code == 0 and "run" in top.output and "status" in top.output
    run = cli.invoke(app, ["run", "-h"])
    assert run.exit_code == 0 and "--dry-run" in run.output


def test_help_does_not_import_torch_nor_matplotlib() -> None:
    code = "import sys, minco_cli.cli; print(sorted(m for m in ('torch', 'ray', 'wandb', 'matplotlib') if m in sys.modules))"
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert loaded.stdout.strip() == "[]"


def test_a_dry_run_of_a_dmc_recipe_does_not_import_torch(tmp_path) -> None:
    # The dry run checks task names and env options in the suites' modules; torch there would cost
    # seconds of import (only the model reads state frames back)
    code = (
        "import sys; from typer.testing import CliRunner; from minco_cli.cli import app; "
        f"outcome = CliRunner().invoke(app, ['run', 'standard_dmc', '--dry-run', '--results', {str(tmp_path)!r}]); "
        "print(outcome.exit_code, 'minco_cli.envs.dmc' in sys.modules, 'torch' in sys.modules)"
    )
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert loaded.stdout.split()[-3:] == ["0", "True", "False"]


# Runs launch.main() in a fresh interpreter with the restart replaced by a probe that records
# whether the CLI was already imported when the restart was asked for.
_LAUNCH_PROBE = """
import sys
from minco_cli import allocator
asked = []
allocator.reexec_with_preferred_allocator = lambda: asked.append("minco_cli.cli" in sys.modules)
sys.argv = ["minco", *sys.argv[1:]]
from minco_cli.launch import main
try:
    main()
except SystemExit:
    pass
print("restart asked with the CLI loaded:", asked, file=sys.stderr)
"""


def _launch_probe(*arguments: str) -> str:
    probe = subprocess.run([sys.executable, "-c", _LAUNCH_PROBE, *arguments], capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    return probe.stderr.strip().splitlines()[-1]


def test_training_commands_restart_before_the_cli_is_imported_and_others_do_not_restart() -> None:
    # a restart repeats every import made before it, so it must come first
    assert _launch_probe("bench", "trainer", "--help") == "restart asked with the CLI loaded: [False]"
    assert _launch_probe("table", "--help") == "restart asked with the CLI loaded: []"
