"""Statistics over seeds and tasks: cell mean and std, normalised scores, IQM / median / mean /
optimality gap and probability of improvement with stratified-bootstrap confidence intervals,
performance profiles, and mean curves with std or bootstrap bands.

The bootstrap is rliable's (``rliable.library.get_interval_estimates``): it resamples runs
within each task (strata), so tasks with different seed counts are fine. As in rliable, the IQM
pools every run of every task (the mean of the middle 50% of scores), the median is the median
over tasks of each task's mean, the mean is the average over tasks of each task's mean, the
optimality gap is the average over tasks of each task's mean shortfall below a score of 1, and
the probability of improvement P(X > Y) is the average over tasks of the Mann-Whitney probability
that a run of X scores above a run of Y (on the tasks both ran).
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from .final import FinalSpec, ends_before, final_value
from .grouping import RunGroup
from .load import Run, config_value

CONFIDENCE = 0.95
DEFAULT_BOOTSTRAP_REPS = 2000
# A confidence interval over fewer runs than this (per task, or per step of a curve) is flagged.
MIN_CI_SEEDS = 3
# Per-env-step reward bound of each task, the factor from episode length to the best return.
# dm-control rewards lie in [0, 1]. ManiSkill: RePo's dense rewards (ported by the benchmarks
# issue): reaching (<= 1) + 0.5 * gripping + 5 * pushing or lifting, i.e. at most 6.5;
# TurnFaucet's (ManiSkill2's): 10 on success, else at most 1 + 3 + 5.
_DMC_STEP_BOUND = 1.0
_MANISKILL_STEP_BOUNDS = {"PushCube": 6.5, "LiftCube": 6.5, "TurnFaucet": 10.0}
_DEFAULT_EPISODE_STEPS = {"dmc": 1000, "dmc_distracted": 1000, "maniskill": 100}
# RePo's ManiSkill tasks end every episode after 100 steps, whatever the wrapper's time limit.
_MANISKILL_EPISODE_STEPS = 100
NORMALISATION_NOTE = (
    "normalised score = final return / best possible episode return: DMC return / 1000 (reward <= 1 "
    "per env step, 1000-step episodes; generally / env.time_limit); ManiSkill PushCube and LiftCube "
    "return / (6.5 x 100 steps), RePo's dense-reward bound and episode length, TurnFaucet return / "
    "(10 x 100 steps), ManiSkill2's success reward. Other tasks (toy) have no normalisation and are "
    "left out of aggregates."
)


@dataclass(frozen=True)
class SeedStats:
    """Final returns of one cell over its seeds."""

    mean: float
    std: float | None  # sample std (ddof=1); None for a single seed
    seeds: int
    partial: bool  # some run has no summary.json yet (still going or stopped early)
    ended: int  # runs left out because their last evaluation comes before ``--at``


@dataclass(frozen=True)
class Interval:
    """A point estimate with its confidence interval."""

    point: float
    low: float
    high: float


@dataclass(frozen=True)
class Aggregate:
    """IQM, median, mean and optimality gap of normalised scores over a set of tasks and their runs."""

    iqm: Interval
    median: Interval
    mean: Interval
    optimality_gap: Interval
    tasks: int
    runs: int
    fewest_runs: int  # the smallest number of runs on any one task: below 3 a CI means little


@dataclass(frozen=True)
class Profile:
    """Fraction of runs with normalised score above each threshold, with its confidence band."""

    thresholds: np.ndarray
    fraction: np.ndarray
    low: np.ndarray
    high: np.ndarray


class Band(StrEnum):
    """What the band around a mean curve shows."""

    std = "std"  # one sample std over seeds
    ci = "ci"  # 95% bootstrap CI of the mean over seeds


@dataclass(frozen=True)
class MeanCurve:
    """Mean over seeds of eval return at each env step, its band, and how many seeds reach it."""

    env_steps: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    seeds: np.ndarray


def final_values(runs: Sequence[Run], spec: FinalSpec) -> list[tuple[Run, float]]:
    """(run, final return) for each run that has one under ``spec`` (runs that end before ``--at`` have none)."""
    values = []
    for run in runs:
        final = None if ends_before(run, spec) else final_value(run, spec)
        if final is not None:
            values.append((run, final.value))
    return values


def seed_stats(runs: Sequence[Run], spec: FinalSpec) -> SeedStats | None:
    """Mean and std over seeds of the final return; None when no run has one."""
    values = final_values(runs, spec)
    if not values:
        return None
    returns = np.array([value for _, value in values])
    std = float(np.std(returns, ddof=1)) if returns.size > 1 else None
    partial = any(not run.finished for run, _ in values)
    ended = sum(ends_before(run, spec) for run in runs)
    return SeedStats(float(np.mean(returns)), std, int(returns.size), partial, ended)


def max_episode_return(task: str, config: dict[str, Any]) -> float | None:
    """The best possible episode return of a task, or None when it cannot be defined."""
    suite, _, name = task.partition(":")
    if suite in ("dmc", "dmc_distracted"):
        step_bound: float | None = _DMC_STEP_BOUND
    elif suite == "maniskill":
        step_bound = _MANISKILL_STEP_BOUNDS.get(name)
    else:
        step_bound = None
    if step_bound is None:
        return None
    episode_steps = float(config_value(config, "env.time_limit") or _DEFAULT_EPISODE_STEPS[suite])
    if suite == "maniskill":
        episode_steps = min(episode_steps, _MANISKILL_EPISODE_STEPS)
    return step_bound * episode_steps


def normalised_scores(runs: Sequence[Run], spec: FinalSpec) -> np.ndarray | None:
    """Final returns of the runs divided by the task's best episode return; None if undefined."""
    scores = []
    for run, value in final_values(runs, spec):
        best = max_episode_return(run.task, run.config)
        if best is None:
            return None
        scores.append(value / best)
    return np.array(scores, dtype=np.float64)


ScoresBySuite = dict[str, dict[str, dict[str, np.ndarray]]]


def normalised_scores_by_suite(groups: Iterable[RunGroup], spec: FinalSpec) -> ScoresBySuite:
    """suite -> group label -> task -> normalised final scores (tasks without normalisation left out)."""
    scores: ScoresBySuite = defaultdict(lambda: defaultdict(dict))
    for group in groups:
        values = normalised_scores(group.runs, spec)
        if values is not None and values.size:
            scores[group.task.partition(":")[0]][group.label][group.task] = values
    return {suite: dict(per_label) for suite, per_label in scores.items()}


# The bootstrap calls the statistics below thousands of times per table cell, so they are plain
# numpy: rliable's own (scipy.stats.trim_mean, scipy.stats.mannwhitneyu) spend about a millisecond
# per call in scipy's argument handling, which made `minco table` take seconds per group.
# tests/reports/test_reports_stats.py checks both against rliable's functions.


def interquartile_mean(scores: np.ndarray) -> float:
    """rliable's IQM: the mean of all scores with the lowest and highest quarter (rounded down) cut."""
    ordered = np.sort(scores, axis=None)
    cut = int(0.25 * ordered.size)
    return float(ordered[cut : ordered.size - cut].mean())


def improvement_probability(scores_x: np.ndarray, scores_y: np.ndarray) -> float:
    """rliable's P(X > Y) on one task: the Mann-Whitney U of X over Y divided by the number of pairs,
    i.e. the share of (x, y) pairs with x > y, ties counting one half."""
    signs = np.sign(scores_x[:, None] - scores_y[None, :])
    return float((signs.mean() + 1.0) / 2.0)


def bootstrap_aggregate(scores_by_task: Sequence[np.ndarray], reps: int, seed: int = 0) -> Aggregate:
    """IQM, median, mean and optimality gap over tasks and runs, with stratified-bootstrap 95% CIs (rliable)."""

    def aggregates(*per_task: np.ndarray) -> np.ndarray:
        task_means = np.array([scores.mean() for scores in per_task])
        return np.array(
            [
                interquartile_mean(np.concatenate(per_task)),
                np.median(task_means),
                np.mean(task_means),
                np.mean([1.0 - np.minimum(scores, 1.0).mean() for scores in per_task]),
            ]
        )

    point, bounds = _interval_estimates(scores_by_task, aggregates, reps, seed)
    iqm, median, mean, gap = (
        Interval(float(point[index]), float(bounds[0, index]), float(bounds[1, index])) for index in range(4)
    )
    return Aggregate(
        iqm=iqm,
        median=median,
        mean=mean,
        optimality_gap=gap,
        tasks=len(scores_by_task),
        runs=int(sum(scores.size for scores in scores_by_task)),
        fewest_runs=min(int(scores.size) for scores in scores_by_task),
    )


def probability_of_improvement(
    better: dict[str, np.ndarray], worse: dict[str, np.ndarray], reps: int, seed: int = 0
) -> Interval | None:
    """P(X > Y) on the tasks both ran, with a stratified-bootstrap 95% CI (rliable); None without common tasks."""
    tasks = sorted(set(better) & set(worse))
    if not tasks:
        return None

    def improvement(*arrays: np.ndarray) -> np.ndarray:
        pairs = zip(arrays[: len(tasks)], arrays[len(tasks) :], strict=True)
        return np.array([np.mean([improvement_probability(x, y) for x, y in pairs])])

    point, bounds = _interval_estimates([better[t] for t in tasks] + [worse[t] for t in tasks], improvement, reps, seed)
    return Interval(float(point[0]), float(bounds[0, 0]), float(bounds[1, 0]))


def performance_profile(
    scores_by_task: Sequence[np.ndarray], thresholds: np.ndarray, reps: int, seed: int = 0
) -> Profile:
    """The run-score distribution (share of runs scoring above tau) with stratified-bootstrap CIs."""

    def share_above(*per_task: np.ndarray) -> np.ndarray:
        pooled = np.concatenate(per_task)
        return (pooled[:, None] > thresholds[None, :]).mean(axis=0)

    point, bounds = _interval_estimates(scores_by_task, share_above, reps, seed)
    return Profile(thresholds, point, bounds[0], bounds[1])


@contextmanager
def _global_numpy_seed(seed: int) -> Iterator[None]:
    """Seed numpy's global generator for the block, then give the caller's state back.

    rliable 1.2 draws its resamples with ``np.random.choice``, not from the ``random_state`` it is
    handed, so without this the same table printed different confidence bounds each time.
    """
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(saved)


def _interval_estimates(
    scores_by_task: Sequence[np.ndarray], statistic: Any, reps: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """rliable's stratified bootstrap (percentile CIs) over per-task score arrays."""
    from rliable import library

    if not scores_by_task or any(scores.size == 0 for scores in scores_by_task):
        raise ValueError("every task needs at least one score")
    # A list of per-task arrays makes rliable resample each task's runs on their own.
    with warnings.catch_warnings(), _global_numpy_seed(seed):
        # arch, under rliable, deprecates the RandomState argument that rliable still passes.
        warnings.simplefilter("ignore", FutureWarning)
        points, intervals = library.get_interval_estimates(
            {"scores": list(scores_by_task)},
            statistic,
            reps=reps,
            confidence_interval_size=CONFIDENCE,
            random_state=np.random.RandomState(seed),
        )
    return np.asarray(points["scores"]), np.asarray(intervals["scores"])


def smoothed(returns: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over ``window`` evaluations (fewer at the start); 1 = unchanged."""
    if window <= 1:
        return returns
    sums = np.cumsum(np.concatenate([[0.0], returns]))
    ends = np.arange(1, returns.size + 1)
    starts = np.maximum(ends - window, 0)
    return (sums[ends] - sums[starts]) / (ends - starts)


def mean_curve(
    runs: Sequence[Run], band: Band = Band.std, smooth: int = 1, reps: int = DEFAULT_BOOTSTRAP_REPS
) -> MeanCurve | None:
    """Mean over runs of eval return on the union of their eval steps, with a std or CI band.

    Each run is (optionally smoothed over ``smooth`` evaluations, then) linearly interpolated
    between its own evaluations and counts only within its own range, so a seed that is still
    going (or evaluated at other steps) does not drag the mean down where it has no data.
    """
    curves = [run.evals for run in runs if len(run.evals)]
    if not curves:
        return None
    grid = np.unique(np.concatenate([curve.env_steps for curve in curves]))
    values = np.full((len(curves), grid.size), np.nan)
    for row, curve in enumerate(curves):
        covered = (grid >= curve.env_steps[0]) & (grid <= curve.env_steps[-1])
        values[row, covered] = np.interp(grid[covered], curve.env_steps, smoothed(curve.returns, smooth))
    seeds = np.sum(~np.isnan(values), axis=0)
    mean = np.nanmean(values, axis=0)
    if band is Band.ci:
        low, high = _mean_intervals([column[~np.isnan(column)] for column in values.T], reps)
        return MeanCurve(grid, mean, low, high, seeds)
    # Sample std over the runs present, as in the tables; one run alone has no spread.
    squares = np.nansum((values - mean) ** 2, axis=0)
    deviation = np.sqrt(squares / np.maximum(seeds - 1, 1))
    return MeanCurve(grid, mean, mean - deviation, mean + deviation, seeds)


def _mean_intervals(values_by_step: Sequence[np.ndarray], reps: int) -> tuple[np.ndarray, np.ndarray]:
    """95% bootstrap CIs of the mean at each step, resampling the runs present at that step (rliable)."""

    def step_means(*per_step: np.ndarray) -> np.ndarray:
        return np.array([values.mean() for values in per_step])

    _, bounds = _interval_estimates(values_by_step, step_means, reps, seed=0)
    return bounds[0], bounds[1]
