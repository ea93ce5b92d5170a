"""Broken and hostile results roots: clean errors (exit 2, the path named), nothing written
through a link, modes that follow the umask, no stale temporaries, a read-only root still read.

The runner runs stand-in jobs (no training). The full disk is a small file-size limit
(``RLIMIT_FSIZE``) on a subprocess; the read-only root is a read-only bind mount in a private
mount namespace (``unshare -m``), skipped where the machine does not allow one.
"""

from __future__ import annotations

import json
import os
import re
import resource
import shutil
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from cli_app import app
from runner_helpers import CLI_APP, JOBS, toy_recipe
from typer.testing import CliRunner

from minco_cli.atomic import DiskFullError, atomic_write, atomic_write_json, remove_stale_temporaries
from minco_cli.runner import provenance
from minco_cli.runner.api import plan
from minco_cli.runner.execute import run_dir_lock
from minco_cli.runner.paths import REPO_ROOT
from minco_cli.runner.queue import QUEUE_FILE
from minco_cli.trainer.presets import resolve_config
from minco_cli.trainer.run import train

JOB = ["--job", f"{JOBS}:counting_job"]


def _says(output: str, text: str) -> bool:
    """Whether ``output`` holds ``text``, whitespace aside (rich wraps long paths and sentences)."""
    return "".join(text.split()) in "".join(output.split())


def _run(recipe: Path, results: Path, *extra: str) -> tuple[int, str]:
    outcome = CliRunner().invoke(app, ["run", str(recipe), "--results", str(results), *JOB, *extra])
    return outcome.exit_code, outcome.output


@pytest.fixture
def recipe(write_recipe) -> Path:
    return write_recipe(toy_recipe(seeds=1, extra="resources: {max_attempts: 1}\n"))


@pytest.mark.parametrize("dry_run", [True, False])
def test_a_file_given_as_results_is_bad_input(recipe: Path, tmp_path: Path, dry_run: bool) -> None:
    results = tmp_path / "not-a-directory"
    results.write_text("keep me")
    code, output = _run(recipe, results, *(["--dry-run"] if dry_run else []))
    assert code == 2 and _says(output, f"{results} is not a directory")
    status = CliRunner().invoke(app, ["status", str(results)])
    assert status.exit_code == 2 and _says(status.output, f"{results} is not a directory")
    assert results.read_text() == "keep me"


def test_status_takes_the_root_as_its_argument_or_as_results_like_run(recipe: Path, tmp_path: Path) -> None:
    results = tmp_path / "results"
    assert _run(recipe, results)[0] == 0
    cli = CliRunner(env={"COLUMNS": "300"})
    as_argument, as_option = (cli.invoke(app, ["status", *args]) for args in ([str(results)], ["--results", str(results)]))
    assert as_argument.exit_code == 0 and "2 done" in as_argument.output
    assert as_option.exit_code == 0 and as_option.output == as_argument.output


def test_a_corrupt_queue_is_bad_input_for_run_dry_run_and_status(recipe: Path, tmp_path: Path) -> None:
    results = tmp_path / "results"
    results.mkdir()
    garbage = b"\x00garbage, not SQLite" * 100
    (results / QUEUE_FILE).write_bytes(garbage)
    for extra in ([], ["--dry-run"]):
        code, output = _run(recipe, results, *extra)
        assert code == 2 and _says(output, "is not a usable job queue") and "Traceback" not in output
    assert (results / QUEUE_FILE).read_bytes() == garbage
    status = CliRunner().invoke(app, ["status", str(results)])
    assert status.exit_code == 2 and _says(status.output, "is not a usable job queue")


def test_a_queue_that_is_a_symlink_is_never_opened(recipe: Path, tmp_path: Path) -> None:
    results, elsewhere = tmp_path / "results", tmp_path / "elsewhere.sqlite"
    results.mkdir()
    (results / QUEUE_FILE).symlink_to(elsewhere)
    code, output = _run(recipe, results)
    assert code == 2 and _says(output, "is not a regular file")
    assert not elsewhere.exists()


@pytest.mark.parametrize("planted", ["log.txt", ".lock", "checkpoint"])
def test_a_symlink_planted_in_a_run_directory_fails_the_job_and_writes_nothing_outside(
    recipe: Path, tmp_path: Path, planted: str
) -> None:
    results, outside = tmp_path / "results", tmp_path / "outside"
    _, grid = plan(recipe)
    victim = results / grid.jobs[0].run_dir
    victim.mkdir(parents=True)
    (victim / planted).symlink_to(outside)
    code, _ = _run(recipe, results)
    assert code == 1
    assert not outside.exists()
    status = CliRunner().invoke(app, ["status", str(results)])
    assert _says(status.output, f"{victim / planted} is a symbolic link")
    assert "1 done, 1 failed" in status.output


def test_a_run_directory_that_is_a_symlink_is_not_followed(recipe: Path, tmp_path: Path) -> None:
    results, outside = tmp_path / "results", tmp_path / "outside"
    outside.mkdir()
    _, grid = plan(recipe)
    victim = results / grid.jobs[1].run_dir
    victim.parent.mkdir(parents=True)
    victim.symlink_to(outside)
    code, output = _run(recipe, results)
    assert code == 2 and _says(output, "escapes the results root") and "Traceback" not in output
    assert list(outside.iterdir()) == []


def test_the_lock_is_never_taken_through_a_link(tmp_path: Path) -> None:
    (tmp_path / ".lock").symlink_to(tmp_path / "target")
    with pytest.raises(OSError), run_dir_lock(tmp_path, timeout_s=0.1):
        pass
    assert not (tmp_path / "target").exists()


@pytest.mark.parametrize(("umask", "mode"), [(0o002, 0o664), (0o022, 0o644), (0o077, 0o600)])
def test_atomic_writes_follow_the_umask(tmp_path: Path, umask: int, mode: int) -> None:
    previous = os.umask(umask)
    try:
        atomic_write_json(tmp_path / "shared.json", {"a": 1})
    finally:
        os.umask(previous)
    assert (tmp_path / "shared.json").stat().st_mode & 0o777 == mode


def test_stale_temporaries_are_removed_and_nothing_else(tmp_path: Path) -> None:
    (tmp_path / "checkpoint").mkdir()
    stale = [tmp_path / "checkpoint" / ".state.pt.k3j_x9a1.tmp", tmp_path / ".progress.json.abcdefgh.tmp"]
    kept = [tmp_path / "checkpoint" / "state.pt", tmp_path / "notes.tmp", tmp_path / ".hidden"]
    for path in stale + kept:
        path.write_bytes(b"x")
    link = tmp_path / ".config.json.zzzzzzzz.tmp"
    link.symlink_to(tmp_path / "notes.tmp")
    assert sorted(remove_stale_temporaries(tmp_path)) == sorted(stale)
    assert all(path.exists() for path in kept) and link.is_symlink()


def test_the_trainer_clears_stale_temporaries_when_it_starts(tmp_path: Path) -> None:
    config = resolve_config("dreamer", "toy:reach", 0)
    (tmp_path / "checkpoint").mkdir()
    stale = tmp_path / "checkpoint" / ".state.pt.a1b2c3d4.tmp"
    stale.write_bytes(b"\0" * 1024)
    atomic_write_json(tmp_path / "config.json", config.to_dict())
    atomic_write_json(tmp_path / "summary.json", {"status": "done"})  # finished: nothing trains
    assert train(config, tmp_path) == {"status": "done"}
    assert not stale.exists()


def _limited(command: list[str], limit_bytes: int, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``command`` with files limited to ``limit_bytes`` (writes past it fail with EFBIG)."""

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    environment = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1",
                   "PYTHONPATH": os.pathsep.join([str(REPO_ROOT), str(Path(__file__).parent)])}
    return subprocess.run(command, preexec_fn=limit, capture_output=True, text=True, cwd=cwd, env=environment,
                          timeout=300, check=False)


def test_a_full_disk_under_the_queue_is_bad_input_naming_it_and_leaves_the_root_usable(recipe: Path, tmp_path: Path) -> None:
    results = tmp_path / "results"
    completed = _limited([sys.executable, str(CLI_APP), "run", str(recipe), "--results", str(results), *JOB],
                         8 * 1024, REPO_ROOT)
    output = completed.stdout + completed.stderr
    assert completed.returncode == 2, output
    assert _says(output, f"{results / QUEUE_FILE}: no space left") and "Traceback" not in output
    assert _run(recipe, results)[0] == 0  # with space again, the same root runs to the end


def test_a_full_disk_during_a_checkpoint_names_the_file_and_keeps_the_old_one(tmp_path: Path) -> None:
    script = (
        "import sys, torch\n"
        "from pathlib import Path\n"
        "from minco_cli.atomic import DiskFullError, atomic_write\n"
        "target = Path(sys.argv[1])\n"
        "try:\n"
        "    atomic_write(target, lambda stream: torch.save({'w': torch.zeros(100_000)}, stream))\n"
        "except DiskFullError as error:\n"
        "    print('DiskFullError', error)\n"
    )
    target = tmp_path / "checkpoint" / "state.pt"
    atomic_write(target, lambda stream: stream.write(b"previous checkpoint"))
    completed = _limited([sys.executable, "-c", script, str(target)], 64 * 1024, tmp_path)
    assert completed.returncode == 0, completed.stderr
    assert f"no space left to write {target}" in completed.stdout
    assert target.read_bytes() == b"previous checkpoint"
    assert sorted(path.name for path in target.parent.iterdir()) == ["state.pt"]
    assert issubclass(DiskFullError, OSError)


def test_a_read_only_root_is_read_by_status_and_refused_by_run_only_when_a_job_must_run(
        recipe: Path, tmp_path: Path) -> None:
    results, mounted = tmp_path / "results", tmp_path / "read-only"
    assert _run(recipe, results)[0] == 0
    mounted.mkdir()
    if shutil.which("unshare") is None:
        pytest.skip("no unshare(1) for a private read-only mount")
    cli = f"{sys.executable} {CLI_APP}"
    run = f"{cli} run {recipe} --results {mounted} {' '.join(JOB)}"
    commands = {"status": f"{cli} status {mounted}", "all-done": run, "new-seed": f"{run} --seeds 0,1",
                "forced": f"{run} --force"}
    script = (f"mount --bind {results} {mounted} && mount -o remount,bind,ro {mounted} || exit 97; "
              + "; ".join(f"{command} 2>&1; echo @{name}=$?" for name, command in commands.items()))
    completed = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True,
                               cwd=REPO_ROOT, timeout=300, check=False)
    if completed.returncode != 0:
        pytest.skip(f"no private read-only mount here: {completed.stderr.strip()[:200]}")
    pieces = re.split(r"@([\w-]+)=(\d+)\n", completed.stdout)
    outcomes = {name: (int(code), text) for text, name, code in zip(pieces[0::3], pieces[1::3], pieces[2::3])}
    assert list(outcomes) == list(commands) and "Traceback" not in completed.stdout
    assert outcomes["status"][0] == 0 and "2 done" in outcomes["status"][1]
    code, output = outcomes["all-done"]
    assert code == 0 and _says(output, "2 job(s): 2 already done") and _says(output, f"{mounted} cannot be written")
    code, output = outcomes["new-seed"]
    assert code == 2 and _says(output, "the results root is read-only")
    code, output = outcomes["forced"]
    assert code == 2 and _says(output, f"error: cannot write under the results root {mounted} (Read-only file system")


def test_git_provenance_takes_no_index_lock(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[dict[str, str]] = []

    def fake_run(command: list[str], **options: object) -> subprocess.CompletedProcess[str]:
        seen.append(dict(options["env"]))  # type: ignore[arg-type]
        return subprocess.CompletedProcess(command, 0, stdout="", stderr="")

    monkeypatch.setattr(provenance.subprocess, "run", fake_run)
    provenance.git_state()
    assert len(seen) == 2 and all(env["GIT_OPTIONAL_LOCKS"] == "0" for env in seen)


def test_a_job_json_written_by_a_runner_is_readable_by_the_group(recipe: Path, tmp_path: Path) -> None:
    previous = os.umask(0o002)
    try:
        assert _run(recipe, tmp_path / "results")[0] == 0
    finally:
        os.umask(previous)
    _, grid = plan(recipe)
    job_json = tmp_path / "results" / grid.jobs[0].run_dir / "job.json"
    assert json.loads(job_json.read_text())["hash"] == grid.jobs[0].hash
    assert job_json.stat().st_mode & 0o060 == 0o060
    assert sqlite3.connect(tmp_path / "results" / QUEUE_FILE).execute("SELECT COUNT(*) FROM jobs").fetchone() == (2,)


def test_a_job_clears_what_a_killed_attempt_left_half_written(recipe: Path, tmp_path: Path) -> None:
    results = tmp_path / "results"
    _, grid = plan(recipe)
    run_dir = results / grid.jobs[0].run_dir
    (run_dir / "checkpoint").mkdir(parents=True)
    stale = [run_dir / ".job.json.q1w2e3r4.tmp", run_dir / "checkpoint" / ".state.pt.a1b2c3d4.tmp"]
    for path in stale:
        path.write_bytes(b"\0" * 4096)
    assert _run(recipe, results)[0] == 0
    assert not any(path.exists() for path in stale)


def test_force_never_deletes_through_a_link(recipe: Path, tmp_path: Path) -> None:
    results = tmp_path / "results"
    assert _run(recipe, results)[0] == 0
    _, grid = plan(recipe)
    first, second = (results / job.run_dir for job in grid.jobs)
    shutil.rmtree(first)
    first.symlink_to(second)  # --force on the first job must not empty the second one's run
    code, output = _run(recipe, results, "--force")
    assert code == 2 and _says(output, f"{first} is a symbolic link; remove it before --force")
    assert (second / "summary.json").exists()
