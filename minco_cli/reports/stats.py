"""Statistics over seeds and tasks: cell mean and std, normalised scores, IQM / mean with
stratified-bootstrap confidence intervals, performance profiles, and mean curves with bands.

The bootstrap is rliable's (``rliable.library.get_interval_estimates``): it resamples runs
within each task (strata), so tasks with different seed counts are fine. As in rliable, the IQM
pools every run of every task (the mean of the middle 50% of scores) and the mean is the average
over tasks of each task's mean over runs.
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .final import FinalSpec, final_value
from .grouping import RunGroup
from .load import Run, config_value

CONFIDENCE = 0.95
DEFAULT_BOOTSTRAP_REPS = 2000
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


@dataclass(frozen=True)
class Interval:
    """A point estimate with its confidence interval."""

    point: float
    low: float
    high: float


@dataclass(frozen=True)
class Aggregate:
    """IQM and mean of normalised scores over a set of tasks and their runs."""

    iqm: Interval
    mean: Interval
    tasks: int
    runs: int


@dataclass(frozen=True)
class Profile:
    """Fraction of runs with normalised score above each threshold, with its confidence band."""

    thresholds: np.ndarray
    fraction: np.ndarray
    low: np.ndarray
    high: np.ndarray


@dataclass(frozen=True)
class MeanCurve:
    """Mean and std over seeds of eval return at each env step, and how many seeds reach it."""

    env_steps: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    seeds: np.ndarray


def final_values(runs: Sequence[Run], spec: FinalSpec) -> list[tuple[Run, float]]:
    """(run, final return) for each run that has one under ``spec``."""
    values = []
    for run in runs:
        final = final_value(run, spec)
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
    return SeedStats(float(np.mean(returns)), std, int(returns.size), partial)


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


def normalised_scores_by_suite(groups: dict[tuple[str, str], RunGroup], spec: FinalSpec) -> ScoresBySuite:
    """suite -> method -> task -> normalised final scores (tasks without normalisation left out)."""
    scores: ScoresBySuite = defaultdict(lambda: defaultdict(dict))
    for (method, task), group in groups.items():
        values = normalised_scores(group.runs, spec)
        if values is not None and values.size:
            scores[task.partition(":")[0]][method][task] = values
    return {suite: dict(per_method) for suite, per_method in scores.items()}


def bootstrap_aggregate(scores_by_task: Sequence[np.ndarray], reps: int, seed: int = 0) -> Aggregate:
    """IQM and mean over all runs of all tasks, with stratified-bootstrap 95% CIs (rliable)."""
    from rliable import metrics

    def iqm_and_mean(*per_task: np.ndarray) -> np.ndarray:
        # As rliable defines them: IQM over all runs pooled, mean over tasks of per-task means.
        iqm = metrics.aggregate_iqm(np.concatenate(per_task))
        return np.array([iqm, np.mean([scores.mean() for scores in per_task])])

    point, bounds = _interval_estimates(scores_by_task, iqm_and_mean, reps, seed)
    return Aggregate(
        iqm=Interval(float(point[0]), float(bounds[0, 0]), float(bounds[1, 0])),
        mean=Interval(float(point[1]), float(bounds[0, 1]), float(bounds[1, 1])),
        tasks=len(scores_by_task),
        runs=int(sum(scores.size for scores in scores_by_task)),
    )


def performance_profile(
    scores_by_task: Sequence[np.ndarray], thresholds: np.ndarray, reps: int, seed: int = 0
) -> Profile:
    """The run-score distribution (share of runs scoring above tau) with stratified-bootstrap CIs."""

    def share_above(*per_task: np.ndarray) -> np.ndarray:
        pooled = np.concatenate(per_task)
        return (pooled[:, None] > thresholds[None, :]).mean(axis=0)

    point, bounds = _interval_estimates(scores_by_task, share_above, reps, seed)
    return Profile(thresholds, point, bounds[0], bounds[1])


def _interval_estimates(
    scores_by_task: Sequence[np.ndarray], statistic: Any, reps: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """rliable's stratified bootstrap (percentile CIs) over per-task score arrays."""
    from rliable import library

    if not scores_by_task or any(scores.size == 0 for scores in scores_by_task):
        raise ValueError("every task needs at least one score")
    # A list of per-task arrays makes rliable resample each task's runs on their own.
    with warnings.catch_warnings():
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


def mean_curve(runs: Sequence[Run]) -> MeanCurve | None:
    """Mean and std over runs of eval return on the union of their eval steps.

    Each run is linearly interpolated between its own evaluations and counts only within its
    own range, so a seed that is still going (or evaluated at other steps) does not drag the
    mean down where it has no data.
    """
    curves = [run.evals for run in runs if len(run.evals)]
    if not curves:
        return None
    grid = np.unique(np.concatenate([curve.env_steps for curve in curves]))
    values = np.full((len(curves), grid.size), np.nan)
    for row, curve in enumerate(curves):
        covered = (grid >= curve.env_steps[0]) & (grid <= curve.env_steps[-1])
        values[row, covered] = np.interp(grid[covered], curve.env_steps, curve.returns)
    seeds = np.sum(~np.isnan(values), axis=0)
    mean = np.nanmean(values, axis=0)
    # Sample std over the runs present, as in the tables; one run alone has no spread.
    squares = np.nansum((values - mean) ** 2, axis=0)
    deviation = np.sqrt(squares / np.maximum(seeds - 1, 1))
    return MeanCurve(grid, mean, deviation, seeds)
