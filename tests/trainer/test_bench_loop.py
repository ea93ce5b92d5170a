"""``minco bench loop`` on the toy task with a tiny agent: every part is measured and the parts make up the step.

Tolerance: the four timed parts lie inside each step's timed interval, so they never exceed the
total; what they leave out (the action clip and repeat loop, the timer calls) is small, so they
cover at least 75 % of it. No other timing is asserted.
"""

import pytest
from typer.testing import CliRunner

from minco_cli.cli import app
from minco_cli.envs import EnvSettings, make_env
from minco_cli.trainer.bench_loop import PARTS, PartClock, TimedSuite, loop_cases, time_loop

PARTS_SHARE_OF_TOTAL = 0.75


def test_parts_are_measured_and_sum_to_the_total(tiny_overrides):
    report = time_loop(loop_cases(["toy:reach"], None), overrides=tiny_overrides, steps=30, batches=[(3, 6), (4, 8)], replay_rows=60)
    (loop,) = report.loops
    assert loop.label == "toy:reach" and loop.steps == 30
    assert all(loop.part_seconds[part] > 0 for part in PARTS)
    parts = sum(loop.part_seconds.values())
    assert PARTS_SHARE_OF_TOTAL * loop.total_seconds <= parts <= loop.total_seconds
    assert loop.ms_per_step("other") >= 0
    assert [(timing.batch_size, timing.sequence_length, timing.gradient_step_measured) for timing in report.sampling] == [
        (3, 6, True),
        (4, 8, False),
    ]
    measured, scaled = report.sampling
    assert measured.seconds_per_sample > 0 and scaled.seconds_per_sample > 0
    assert scaled.seconds_per_gradient_step == pytest.approx(measured.seconds_per_gradient_step * (4 * 8) / (3 * 6))
    # the tiny schedule: 2 gradient steps and 10 agent steps per round, one 20-step eval episode every 2 rounds
    assert loop.round_agent_steps() == 10 and loop.episode_agent_steps == 20
    acting = sum(loop.part_seconds[part] for part in ("policy", "physics", "render"))
    assert loop.eval_seconds_per_round() == pytest.approx(20 * acting / 30 / 2)
    assert 0 < loop.eval_share(measured.seconds_per_gradient_step) < 1
    assert 0 < loop.render_share(measured.seconds_per_gradient_step) < 1
    prefetch = report.prefetch
    assert (prefetch.batch_size, prefetch.sequence_length, prefetch.rounds, prefetch.steps_per_round) == (3, 6, 4, 3)
    assert prefetch.seconds_in_turn > 0 and prefetch.seconds_ahead > 0


def test_timed_suite_changes_no_observation_or_reward():
    settings = EnvSettings(task="toy:reach", time_limit=40)
    plain, timed = make_env(settings, seed=3), make_env(settings, seed=3)
    clock = PartClock()
    timed.env = TimedSuite(timed.env, clock)
    assert (plain.reset(seed=1)[0] == timed.reset(seed=1)[0]).all()
    for action in ([0.5, -0.2], [1.0, 1.0], [-0.3, 0.7]):
        (plain_frame, plain_reward, *_), (timed_frame, timed_reward, *_) = plain.step(action), timed.step(action)
        assert (plain_frame == timed_frame).all() and plain_reward == timed_reward
    assert clock.seconds["physics"] > 0 and clock.seconds["render"] > 0
    assert clock.seconds["policy"] == clock.seconds["replay write"] == 0


def test_mujoco_tasks_run_faithful_and_fast_render():
    cases = loop_cases(["dmc:cartpole-balance", "dmc_distracted:cartpole-balance"], "clips/")
    assert [(case.label, case.options, case.videos) for case in cases] == [
        ("dmc:cartpole-balance faithful", {}, None),
        ("dmc:cartpole-balance fast_render", {"fast_render": True}, None),
        ("dmc_distracted:cartpole-balance faithful", {"protocol": "repo"}, "clips/"),
        ("dmc_distracted:cartpole-balance fast_render", {"protocol": "repo", "fast_render": True}, "clips/"),
    ]


def test_cli_prints_both_tables(tiny_overrides):
    assignments = [arg for key, value in tiny_overrides.items() for arg in ("--set", f"{key}={value}")]
    args = ["bench", "loop", "--task", "reach", "--steps", "12", "--batch", "3x6", "--replay-rows", "40", *assignments]
    result = CliRunner(env={"COLUMNS": "400"}).invoke(app, args)  # no wrapping of the table
    assert result.exit_code == 0, result.output
    for text in ("policy", "physics", "render", "replay write", "agent steps/s", "toy:reach", "next batch 3 x 6", "eval in a second process",
                 "replay.prefetch, measured"):
        assert text in result.output


def test_cli_rejects_a_bad_batch():
    result = CliRunner().invoke(app, ["bench", "loop", "--task", "reach", "--batch", "16by32"])
    assert result.exit_code == 2
    assert "BATCHxLENGTH" in result.output
