"""How many environment steps published pixel-based agents need before their return on a DMC task
reaches a learning check's pass mark: the yardstick for the budget of ``make learning-check-dmc``.

It reads the score files that danijar/dreamerv3 publishes for DeepMind Control from pixels
(``scores/dmc_vision-METHOD.json.gz``: DreamerV3, DrQ-v2, CURL, SAC and PPO, 5 to 10 seeds a task, 1M
environment steps, on the suite's own frames, no distracting video). Give it a checkout of that
repository (``git clone https://github.com/danijar/dreamerv3``) or its ``scores`` folder; nothing of
it is copied into this project.

For each task and method it prints the return near a few environment steps (mean ± std over seeds
of each run's logged returns within 25 % of the step: DreamerV3's files hold 8 episode returns
every 8,000 steps, the others' one evaluation every 20,000) and the first logged step at which a
run's return reaches the task's mark (median and range over seeds, and how many runs never do). A
single logged episode counts, where a check takes the mean of its final evaluation's 5. A run's
curve starts where it was first logged (DreamerV3's at about 8,000 steps), so a mark reached "at"
that step may have been reached before it.

    .venv/bin/python scripts/published_curves.py ~/src/dreamerv3
    .venv/bin/python scripts/published_curves.py ~/src/dreamerv3 --mark cartpole_balance=536.9 --at 20000,40000
"""

from __future__ import annotations

import argparse
import gzip
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# The pass marks that scripts/learning_check.py printed on these tasks: a uniformly random policy's
# mean + max(10, 3 std) over its 20 episodes (docs/learning-check-dmc.md; the video background does
# not change the returns). Task names are the score files', without their "dmc_".
DEFAULT_MARKS: dict[str, float] = {
    "cartpole_balance": 536.9,
    "cartpole_swingup": 143.2,
    "cheetah_run": 17.5,
    "finger_spin": 10.4,
    "walker_stand": 178.8,
    "walker_walk": 67.4,
}
DEFAULT_STEPS = (10_000, 20_000, 50_000, 100_000)
SUITE = "dmc_vision"
WINDOW = 0.25  # returns within this fraction of a step count as that step's


@dataclass(frozen=True)
class Curve:
    """One published run: a method's returns on a task over environment steps."""

    method: str
    task: str
    seed: int
    steps: np.ndarray
    returns: np.ndarray


def scores_folder(path: Path) -> Path:
    """The folder holding the score files: ``path`` itself or its ``scores`` subfolder."""
    for folder in (path, path / "scores"):
        if any(folder.glob(f"{SUITE}-*.json.gz")):
            return folder
    raise FileNotFoundError(f"no {SUITE}-*.json.gz under {path} or {path / 'scores'}: give a checkout of danijar/dreamerv3")


def load_curves(folder: Path) -> list[Curve]:
    """Every run of every ``dmc_vision-METHOD.json.gz`` in ``folder``, task names without ``dmc_``."""
    curves = []
    for path in sorted(folder.glob(f"{SUITE}-*.json.gz")):
        with gzip.open(path, "rt") as stream:
            runs = json.load(stream)
        for run in runs:
            curves.append(Curve(
                method=run["method"], task=run["task"].removeprefix("dmc_"), seed=int(run["seed"]),
                steps=np.asarray(run["xs"], dtype=np.int64), returns=np.asarray(run["ys"], dtype=np.float64),
            ))
    return curves


def return_near(curve: Curve, step: int) -> float | None:
    """The mean of the run's logged returns within ``WINDOW`` of ``step``; None where it logged none there."""
    near = (curve.steps >= step * (1 - WINDOW)) & (curve.steps <= step * (1 + WINDOW))
    return float(curve.returns[near].mean()) if near.any() else None


def first_reaching(curve: Curve, mark: float) -> int | None:
    """The first logged step at which the run's return is at least ``mark``; None if it never is."""
    reached = np.flatnonzero(curve.returns >= mark)
    return int(curve.steps[reached[0]]) if reached.size else None


def _spread(values: list[float]) -> str:
    return f"{np.mean(values):.0f} ± {np.std(values):.0f}" if values else "-"


def task_table(curves: list[Curve], task: str, mark: float, steps: tuple[int, ...]) -> list[str]:
    """Markdown rows, one per method, for ``task``: returns near ``steps`` and when ``mark`` is reached."""
    header = ["method", "runs", "logged from", *(f"return at {step:,}" for step in steps),
              f"first step >= {mark:g}: median (range)", "never"]
    rows = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    on_task = [curve for curve in curves if curve.task == task]
    for method in sorted({curve.method for curve in on_task}):
        runs = [curve for curve in on_task if curve.method == method]
        near = [[value for run in runs if (value := return_near(run, step)) is not None] for step in steps]
        reached = [step for run in runs if (step := first_reaching(run, mark)) is not None]
        first = f"{np.median(reached):,.0f} ({min(reached):,} - {max(reached):,})" if reached else "-"
        logged_from = f"{min(int(run.steps[0]) for run in runs):,}"
        cells = [method, str(len(runs)), logged_from, *map(_spread, near), first, str(len(runs) - len(reached))]
        rows.append("| " + " | ".join(cells) + " |")
    return rows


def _mark(text: str) -> tuple[str, float]:
    task, _, value = text.partition("=")
    try:
        return task.removeprefix("dmc_"), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give TASK=RETURN, e.g. cartpole_balance=536.9") from None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("path", type=Path, help="a checkout of danijar/dreamerv3, or its scores folder")
    parser.add_argument("--mark", type=_mark, action="append", default=[],
                        help="TASK=RETURN (repeatable); default: the learning checks' six tasks and marks")
    parser.add_argument("--at", default=",".join(map(str, DEFAULT_STEPS)),
                        help="comma-separated environment steps to report the return at (default: %(default)s)")
    args = parser.parse_args(argv)
    marks = dict(args.mark) or DEFAULT_MARKS
    try:
        steps = tuple(int(step) for step in args.at.split(","))
    except ValueError:
        parser.error(f"--at {args.at!r}: give whole environment steps separated by commas")
    try:
        curves = load_curves(scores_folder(args.path))
    except (OSError, ValueError, KeyError) as error:  # missing, unreadable or not the expected JSON
        print(f"error: {args.path}: {error}", file=sys.stderr)
        return 2
    known = {curve.task for curve in curves}
    unknown = [task for task in marks if task not in known]
    if unknown:  # before any table, so that a typo does not leave half the output printed
        print(f"error: no task {', '.join(map(repr, unknown))} in the score files; they have {', '.join(sorted(known))}",
              file=sys.stderr)
        return 2
    for task, mark in marks.items():
        print(f"\n{task} (mark {mark:g})\n")
        print("\n".join(task_table(curves, task, mark, steps)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
