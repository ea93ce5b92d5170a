"""The side-by-side harness of ``minco bench trainer --against``, on a stand-in for the authors' code.

The stand-in has the module layout and the calls the harness uses (``common.utils.set_gpu_mode``,
``minco.minco.MInCo`` with ``buffer.push`` and ``train_agent``); each step appends to a log which
worker ran and with which allocator environment, so the test sees the interleaving and that each
worker started with its allocator; each step multiplies one pair of matrices, whose work the
workers count.
"""

import json
import textwrap

import pytest
from typer.testing import CliRunner

from minco_cli.trainer.bench_against import BenchError, Contender, check_authors_checkout, compare


def _standin_checkout(root, log):
    for folder in ("minco/models", "common"):
        (root / folder).mkdir(parents=True, exist_ok=True)
    (root / "minco/__init__.py").write_text("")
    (root / "common/__init__.py").write_text("")
    (root / "minco/models/rssm.py").write_text("")
    (root / "common/buffers.py").write_text("")
    (root / "common/utils.py").write_text("def set_gpu_mode(mode, gpu_id=0):\n    pass\n")
    (root / "minco/minco.py").write_text(textwrap.dedent(f"""
        import json, os
        import torch
        import wandb  # the harness stubs it
        class _Buffer:
            def __init__(self):
                self.rows = 0
            def push(self, obs, action, reward, done):
                self.rows += 1
        class MInCo:
            def __init__(self, config, env, eval_env, logger):
                assert config.batch_size == 50 and config.cross_inv_dynamics and env.action_space.shape == (6,)
                self.buffer = _Buffer()
            def train_agent(self):
                torch.ones(64, 32) @ torch.ones(32, 16)  # the work the harness counts
                with open({str(log)!r}, "a") as stream:
                    stream.write(json.dumps([os.getpid(), os.environ.get("MALLOC_TRIM_THRESHOLD_"), self.buffer.rows]) + "\\n")
        """))
    return root


def test_contenders_step_in_turn_each_with_its_allocator(tmp_path):
    log = tmp_path / "steps.jsonl"
    checkout = _standin_checkout(tmp_path / "authors", log)
    contenders = [Contender("authors", allocator="system"), Contender("authors", allocator="glibc-tuned")]
    results = compare(contenders, checkout, rounds=3, threads=1)
    assert [len(result.seconds) for result in results] == [3, 3]
    assert [result.gflop for result in results] == pytest.approx([2 * 64 * 32 * 16 / 1e9] * 2)  # counted on the warm-up
    assert all(second >= 0 for result in results for second in result.seconds)
    steps = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(steps) == 2 * 4  # one warm-up and three timed steps each
    assert all(rows == 5000 for _, _, rows in steps)  # the whole synthetic replay was pushed
    by_process = {}
    for pid, trim, _ in steps:
        by_process.setdefault(pid, set()).add(trim)
    assert sorted(by_process.values(), key=str) == sorted([{None}, {str(64 * 2**30)}], key=str)
    timed = [pid for pid, _, _ in steps[2:]]  # after both warm-ups: one step each per round
    rounds = [timed[start : start + 2] for start in range(0, len(timed), 2)]
    assert all(len(set(pair)) == 2 for pair in rounds)
    assert rounds[0][0] != rounds[1][0]  # and who goes first rotates


def test_a_folder_that_is_not_the_authors_checkout_is_refused(tmp_path):
    with pytest.raises(BenchError, match="not a checkout of github.com/ShiguangSun/minco"):
        check_authors_checkout(tmp_path)


def test_cli_reports_a_bad_checkout_as_bad_input(tmp_path):
    from minco_cli.cli import app

    result = CliRunner().invoke(app, ["bench", "trainer", "--against", str(tmp_path), "--allocator", "system"])
    assert result.exit_code == 2
    assert "not a checkout" in " ".join(result.output.split())


def test_labels_name_whose_trainer_and_which_preset():
    assert Contender("authors", allocator="system").label == "authors' MInCo [system]"
    assert Contender("minco", "minco", "bf16", "tcmalloc").label == "minco preset bf16 [tcmalloc]"
    assert Contender("minco", "dreamer").name == "dreamer preset"
