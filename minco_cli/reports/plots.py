"""The paper's figures from a results root: learning curves (Fig. 6-7), ablation curves
(Fig. 9, 11), a/b/c sweeps (Fig. 10), gradient conflict (Fig. 5) and performance profiles.

Curves are the mean eval return over seeds with a band of one sample std (``stats.mean_curve``).
Each function returns a :class:`PlotOutcome`: the files written and notes on what was left out.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from enum import StrEnum
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes

from .figures import PlotOutcome, add_legend, file_stem, method_colours, panel_figure, save_figure, steps_axis
from .final import FinalSpec
from .grouping import (
    SUITE_LABELS,
    SWEEP_KEYS,
    RunGroup,
    Setting,
    describe_setting,
    describe_value,
    group_runs,
    main_methods,
    ordered_methods,
    settings_by_cell,
    suite_sort_key,
    task_id_sort_key,
    variants_by_base,
)
from .load import Run
from .paper import PaperNumbers
from .stats import DEFAULT_BOOTSTRAP_REPS, mean_curve, normalised_scores_by_suite, performance_profile

# A panel: its title and its lines, each a label and the runs averaged into it.
Panel = tuple[str, Sequence[tuple[str, Sequence[Run]]]]
PROFILE_THRESHOLDS = np.linspace(0.0, 1.0, 101)


class PlotKind(StrEnum):
    """Figures of ``minco plot``."""

    curves = "curves"
    ablation = "ablation"
    hparams = "hparams"
    conflict = "conflict"
    probe = "probe"
    profile = "profile"


def plot_learning_curves(runs: Sequence[Run], out_dir: Path, paper: PaperNumbers | None = None) -> PlotOutcome:
    """One figure per suite, one panel per task, one line per Table I method."""
    groups = group_runs(runs, paper)
    methods = main_methods(run.method for run in runs)
    outcome = PlotOutcome()
    for suite in sorted({run.suite for run in runs if run.method in methods}, key=suite_sort_key):
        tasks = sorted(
            {task for method, task in groups if method in methods and task.startswith(f"{suite}:")},
            key=task_id_sort_key,
        )
        panels = _method_panels(groups, methods, tasks, panel_title=lambda task: task.partition(":")[2])
        title = f"{SUITE_LABELS.get(suite, suite)}: eval return (mean ± std over seeds)"
        outcome.extend(_curve_figure(panels, title, out_dir, file_stem("curves", suite)))
    return outcome


def plot_ablation_curves(runs: Sequence[Run], out_dir: Path, paper: PaperNumbers | None = None) -> PlotOutcome:
    """Per paper method with variants: a panel per task the variants ran on, the method and its variants."""
    groups = group_runs(runs, paper)
    outcome = PlotOutcome()
    for base, variants in variants_by_base(run.method for run in runs).items():
        methods = [base, *variants]
        tasks = sorted({task for method, task in groups if method in variants}, key=task_id_sort_key)
        panels = _method_panels(groups, methods, tasks, panel_title=str)
        outcome.extend(_curve_figure(panels, f"Ablation of {base}", out_dir, file_stem("ablation", base)))
    if not outcome.paths:
        outcome.notes.append("no ablation variants (e.g. minco-no-inv, repo-simsiam, dreamer-tvd) among the runs")
    return outcome


def _method_panels(
    groups: dict[tuple[str, str], RunGroup],
    methods: Sequence[str],
    tasks: Sequence[str],
    panel_title: Callable[[str], str],
) -> list[Panel]:
    """A panel per task, a line per method that ran it."""
    return [
        (panel_title(task), [(method, groups[(method, task)].runs) for method in methods if (method, task) in groups])
        for task in tasks
    ]


def plot_hparam_sweeps(runs: Sequence[Run], out_dir: Path, paper: PaperNumbers | None = None) -> PlotOutcome:
    """Per method and task with several (a, b, c): panels a, b, c, each varying one around the base.

    The base setting is the cell's primary one (most runs; see ``grouping.group_runs``); the
    panel for ``kl.a`` shows every setting that matches the base in ``kl.b`` and ``kl.c``.
    """
    groups = group_runs(runs, paper)
    outcome = PlotOutcome()
    for (method, task), by_setting in sorted(settings_by_cell(runs).items()):
        if len(by_setting) < 2:
            continue
        base = groups[(method, task)].setting
        panels = [_sweep_panel(index, base, by_setting) for index in range(len(SWEEP_KEYS))]
        title = f"{method} on {task}: time-varying KL weight sweeps"
        outcome.extend(_curve_figure(panels, title, out_dir, file_stem("hparams", method, task), shared_legend=False))
    if not outcome.paths:
        outcome.notes.append("no method and task with runs that differ in kl.a, kl.b or kl.c")
    return outcome


def _sweep_panel(index: int, base: Setting, by_setting: dict[Setting, list[Run]]) -> Panel:
    key = SWEEP_KEYS[index]
    others = [position for position in range(len(SWEEP_KEYS)) if position != index]
    swept = [setting for setting in by_setting if all(setting[position] == base[position] for position in others)]
    # Numbers in increasing order; a setting without the key (None) last.
    swept.sort(key=lambda setting: (setting[index] is None, setting[index] or 0))
    fixed = describe_setting(tuple(base[position] if position in others else None for position in range(len(base))))
    title = f"{key} ({fixed})" if len(swept) > 1 else f"{key}: not swept"
    return title, [(describe_value(key, setting[index]), by_setting[setting]) for setting in swept]


def _curve_figure(
    panels: Sequence[Panel], title: str, out_dir: Path, stem: str, shared_legend: bool = True
) -> PlotOutcome:
    """Draw mean curves with std bands, a panel each; write PNG and PDF.

    ``shared_legend``: one legend under all panels (the same methods everywhere), else one per
    panel (a sweep's labels differ from panel to panel).
    """
    if not panels:
        return PlotOutcome()
    figure, axes = panel_figure(len(panels), title)
    colours = method_colours(list(dict.fromkeys(label for _, lines in panels for label, _ in lines)))
    for axis, (panel_title, lines) in zip(axes, panels, strict=True):
        for label, line_runs in lines:
            _draw_mean_curve(axis, line_runs, label, colours[label])
        axis.set_title(panel_title, fontsize=9)
        steps_axis(axis)
        axis.set_ylabel("eval return", fontsize=9)
        if not shared_legend and lines:
            axis.legend(fontsize=7, frameon=False)
    if shared_legend:
        add_legend(figure, axes)
    return PlotOutcome(paths=save_figure(figure, out_dir, stem))


def _draw_mean_curve(axis: Axes, runs: Sequence[Run], label: str, colour: str) -> None:
    curve = mean_curve(runs)
    if curve is None:
        return
    seeds = int(curve.seeds.max())
    axis.plot(
        curve.env_steps,
        curve.mean,
        color=colour,
        linewidth=1.4,
        label=label,
        marker="o" if curve.env_steps.size == 1 else None,
    )
    axis.fill_between(
        curve.env_steps, curve.mean - curve.std, curve.mean + curve.std, color=colour, alpha=0.2, linewidth=0
    )
    axis.annotate(
        f"n={seeds}",
        (curve.env_steps[-1], curve.mean[-1]),
        fontsize=6,
        color=colour,
        xytext=(2, 0),
        textcoords="offset points",
    )


def plot_gradient_conflict(runs: Sequence[Run], out_dir: Path, paper: PaperNumbers | None = None) -> PlotOutcome:
    """Fig. 5: per task, the share of positive KL/representation gradient cosines per method.

    Each run's share is the fraction of its logged ``grad_cosine`` values above zero; bars are
    the mean over seeds with the sample std as error bar; the dashed line marks 50%.
    """
    groups = group_runs(runs, paper)
    with_cosines = {key: [run for run in group.runs if run.grad_cosines.size] for key, group in groups.items()}
    tasks = sorted({task for (_, task), logged in with_cosines.items() if logged}, key=task_id_sort_key)
    outcome = PlotOutcome()
    silent = sorted({method for (method, task), logged in with_cosines.items() if not logged and task in tasks})
    if silent:
        outcome.notes.append(
            f"no grad_cosine logged by: {', '.join(silent)} (a method needs both a KL and a representation term)"
        )
    if not tasks:
        outcome.notes.append("no run logged grad_cosine (turn on the trainer's gradient diagnostic)")
        return outcome
    title = "Share of positive normalised inner products of the KL and representation gradients"
    figure, axes = panel_figure(len(tasks), title)
    for axis, task in zip(axes, tasks, strict=True):
        methods = ordered_methods(
            method for (method, other), logged in with_cosines.items() if other == task and logged
        )
        shares = [
            [float(np.mean(run.grad_cosines > 0)) * 100 for run in with_cosines[(method, task)]] for method in methods
        ]
        _draw_share_bars(axis, methods, shares)
        axis.set_title(task, fontsize=9)
    outcome.paths = save_figure(figure, out_dir, "conflict")
    return outcome


def _draw_share_bars(axis: Axes, methods: Sequence[str], shares: Sequence[Sequence[float]]) -> None:
    colours = method_colours(methods)
    means = [float(np.mean(values)) for values in shares]
    errors = [float(np.std(values, ddof=1)) if len(values) > 1 else 0.0 for values in shares]
    positions = np.arange(len(methods))
    axis.bar(positions, means, yerr=errors, color=[colours[m] for m in methods], capsize=3, width=0.6)
    for position, mean, error, values in zip(positions, means, errors, shares, strict=True):
        axis.text(float(position), mean + error + 2, f"{mean:.0f}% ({len(values)})", ha="center", fontsize=7)
    axis.axhline(50, color="black", linestyle="--", linewidth=0.8)
    axis.set_xticks(positions, methods, rotation=20, fontsize=8)
    # Room around the bars so that a single method does not fill the panel.
    axis.set_xlim(-0.8, len(methods) - 0.2)
    axis.set_ylim(0, 105)
    axis.set_ylabel("positive inner products (%)", fontsize=9)


def plot_performance_profiles(
    runs: Sequence[Run],
    out_dir: Path,
    spec: FinalSpec,
    paper: PaperNumbers | None = None,
    bootstrap_reps: int = DEFAULT_BOOTSTRAP_REPS,
) -> PlotOutcome:
    """Per suite: the share of runs whose normalised final score exceeds tau, with 95% CI bands."""
    scores = normalised_scores_by_suite(group_runs(runs, paper), spec)
    if not scores:
        return PlotOutcome(notes=["no run with a normalised score (DMC or ManiSkill PushCube/LiftCube) to profile"])
    suites = sorted(scores, key=suite_sort_key)
    figure, axes = panel_figure(len(suites), f"Performance profiles ({spec.describe()})")
    for axis, suite in zip(axes, suites, strict=True):
        methods = ordered_methods(scores[suite])
        colours = method_colours(methods)
        for method in methods:
            profile = performance_profile(list(scores[suite][method].values()), PROFILE_THRESHOLDS, bootstrap_reps)
            axis.plot(profile.thresholds, profile.fraction, color=colours[method], label=method, linewidth=1.4)
            axis.fill_between(
                profile.thresholds, profile.low, profile.high, color=colours[method], alpha=0.2, linewidth=0
            )
        axis.set_title(SUITE_LABELS.get(suite, suite), fontsize=9)
        axis.set_xlabel("normalised score τ", fontsize=9)
        axis.set_ylabel("fraction of runs with score > τ", fontsize=9)
        axis.set_ylim(0, 1.02)
    add_legend(figure, axes)
    return PlotOutcome(paths=save_figure(figure, out_dir, "profile"))
