"""Normalisation, bootstrap CIs (contain the estimate, narrow with more seeds), profiles, curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from reports_fabricate import FakeRun, write_runs

from minco_cli.reports import load_results
from minco_cli.reports.stats import (
    Band,
    bootstrap_aggregate,
    improvement_probability,
    interquartile_mean,
    max_episode_return,
    mean_curve,
    performance_profile,
    probability_of_improvement,
    smoothed,
)


def test_max_episode_return_per_suite() -> None:
    assert max_episode_return("dmc:walker-walk", {}) == 1000.0
    assert max_episode_return("dmc_distracted:cheetah-run", {"env": {"time_limit": 500}}) == 500.0
    assert max_episode_return("maniskill:PushCube", {}) == pytest.approx(650.0)
    assert max_episode_return("maniskill:LiftCube", {"env": {"time_limit": 1000}}) == pytest.approx(650.0)
    assert max_episode_return("maniskill:TurnFaucet", {}) == pytest.approx(1000.0)
    assert max_episode_return("toy:reach", {}) is None


def _scores(rng: np.random.Generator, seeds: int, tasks: int) -> list[np.ndarray]:
    return [np.clip(rng.normal(0.5 + 0.05 * task, 0.1, size=seeds), 0, 1) for task in range(tasks)]


def test_ci_contains_point_and_narrows_with_more_seeds() -> None:
    rng = np.random.default_rng(0)
    few = bootstrap_aggregate(_scores(rng, 3, 4), reps=500)
    many = bootstrap_aggregate(_scores(rng, 30, 4), reps=500)
    for estimate in (few, many):
        for interval in (estimate.iqm, estimate.mean):
            assert interval.low <= interval.point <= interval.high
    assert many.iqm.high - many.iqm.low < few.iqm.high - few.iqm.low
    assert many.mean.high - many.mean.low < few.mean.high - few.mean.low
    assert (few.tasks, few.runs, many.runs) == (4, 12, 120)


def test_aggregate_of_known_scores() -> None:
    # IQM of 1..8 / 8 pools all runs: the middle half is 3..6 -> 4.5 / 8.
    scores = [np.array([1.0, 2.0, 3.0, 4.0]) / 8, np.array([5.0, 6.0, 7.0, 8.0]) / 8]
    estimate = bootstrap_aggregate(scores, reps=200)
    assert estimate.iqm.point == pytest.approx(4.5 / 8)
    assert estimate.mean.point == pytest.approx(4.5 / 8)


def test_unequal_seed_counts_are_fine() -> None:
    estimate = bootstrap_aggregate([np.array([0.2]), np.array([0.4, 0.6, 0.8])], reps=200)
    assert estimate.mean.point == pytest.approx((0.2 + 0.6) / 2)
    assert estimate.runs == 4


def test_performance_profile_shape_and_bounds() -> None:
    thresholds = np.linspace(0, 1, 11)
    profile = performance_profile([np.array([0.25, 0.75]), np.array([0.5, 0.95])], thresholds, reps=200)
    assert profile.fraction[0] == 1.0 and profile.fraction[-1] == 0.0
    assert profile.fraction[5] == pytest.approx(0.5)  # 0.75 and 0.95 above 0.5
    assert np.all(profile.low <= profile.fraction + 1e-12) and np.all(profile.fraction <= profile.high + 1e-12)
    assert np.all(np.diff(profile.fraction) <= 0)


def test_mean_curve_counts_only_seeds_that_reach_a_step(tmp_path: Path) -> None:
    write_runs(
        tmp_path,
        [
            FakeRun("minco", "dmc:walker-walk", 0, [0.0, 100.0, 200.0]),
            FakeRun("minco", "dmc:walker-walk", 1, [0.0, 300.0], finished=False),
        ],
    )
    curve = mean_curve(load_results(tmp_path).runs)
    assert curve.env_steps.tolist() == [0, 10_000, 20_000]
    assert curve.mean.tolist() == [0.0, 200.0, 200.0]
    assert curve.seeds.tolist() == [2, 2, 1]
    spread = np.std([100.0, 300.0], ddof=1)
    assert curve.high[1] - curve.mean[1] == pytest.approx(spread) and curve.low[1] == pytest.approx(200.0 - spread)
    assert curve.low[2] == curve.high[2] == 200.0


def test_mean_curve_ci_band_and_smoothing(tmp_path: Path) -> None:
    write_runs(
        tmp_path,
        [FakeRun("minco", "dmc:walker-walk", seed, [0.0, 100.0 + 10 * seed, 200.0 + 10 * seed]) for seed in range(4)],
    )
    runs = load_results(tmp_path).runs
    curve = mean_curve(runs, Band.ci, reps=200)
    assert curve.mean.tolist() == [0.0, 115.0, 215.0]
    assert np.all(curve.low <= curve.mean) and np.all(curve.mean <= curve.high)
    assert curve.low[0] == curve.high[0] == 0.0  # every seed 0 at the first eval: no width
    # A bootstrap CI of the mean is narrower than one std of the seeds.
    assert curve.high[2] - curve.low[2] < 2 * np.std([200.0, 210.0, 220.0, 230.0], ddof=1)
    trailing = mean_curve(runs, smooth=2)
    assert trailing.mean.tolist() == [0.0, 57.5, 165.0]  # (0 + 115) / 2, (115 + 215) / 2
    assert smoothed(np.array([1.0, 3.0, 5.0, 7.0]), 3).tolist() == [1.0, 2.0, 3.0, 5.0]


def test_median_optimality_gap_and_probability_of_improvement() -> None:
    scores = [np.array([0.2, 0.4]), np.array([0.9]), np.array([1.2, 1.0])]
    estimate = bootstrap_aggregate(scores, reps=200)
    assert estimate.median.point == pytest.approx(0.9)  # task means 0.3, 0.9, 1.1
    # Shortfall below 1 per task: 0.7, 0.1, 0 -> mean 0.2667.
    assert estimate.optimality_gap.point == pytest.approx((0.7 + 0.1 + 0.0) / 3)
    assert estimate.fewest_runs == 1
    better = {"a": np.array([0.8, 0.9]), "b": np.array([0.5, 0.6])}
    worse = {"a": np.array([0.1, 0.2, 0.3]), "b": np.array([0.55, 0.7]), "c": np.array([0.0])}
    # task a: always better (1); task b: 0.5 > 0.55? no, 0.6 > 0.55 yes -> 1 of 4 pairs; c not common.
    improvement = probability_of_improvement(better, worse, reps=200)
    assert improvement.point == pytest.approx((1.0 + 0.25) / 2)
    assert improvement.low <= improvement.point <= improvement.high
    assert probability_of_improvement(better, {"c": np.array([0.0])}, reps=200) is None


@pytest.mark.parametrize("runs", [1, 2, 3, 5, 8, 13])
def test_the_numpy_statistics_equal_rliables(runs: int) -> None:
    from rliable import metrics

    rng = np.random.default_rng(runs)
    for _ in range(20):
        # rounded to tenths, so that ties between runs happen (the Mann-Whitney U counts them 1/2)
        scores_x, scores_y = (np.round(rng.uniform(0, 1, size=(rng.integers(1, runs + 1), 1)), 1) for _ in range(2))
        assert interquartile_mean(scores_x) == pytest.approx(metrics.aggregate_iqm(scores_x), abs=1e-12)
        expected = metrics.probability_of_improvement(scores_x, scores_y)
        assert improvement_probability(scores_x[:, 0], scores_y[:, 0]) == pytest.approx(expected, abs=1e-12)
        assert improvement_probability(scores_x[:, 0], scores_x[:, 0]) == 0.5
    pooled = rng.normal(size=(runs, 4))
    assert interquartile_mean(pooled) == pytest.approx(metrics.aggregate_iqm(pooled), abs=1e-12)


def test_the_same_seed_gives_the_same_intervals_and_leaves_numpys_global_state_alone() -> None:
    scores = _scores(np.random.default_rng(1), 5, 3)
    first = bootstrap_aggregate(scores, reps=300, seed=0)
    np.random.seed(123)  # whatever the caller's global generator is doing
    before = np.random.get_state()[1].copy()
    again = bootstrap_aggregate(scores, reps=300, seed=0)
    assert np.array_equal(np.random.get_state()[1], before)
    assert again == first
    other = bootstrap_aggregate(scores, reps=300, seed=1)
    assert (other.iqm.low, other.iqm.high) != (first.iqm.low, first.iqm.high)
