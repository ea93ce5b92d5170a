"""The paper's figures from a results root: learning curves (Fig. 6-7), ablation curves
(Fig. 9, 11), a/b/c sweeps (Fig. 10), gradient conflict (Fig. 5) and performance profiles.

Every figure draws the groups of ``grouping.group_runs``: one line (or bar) per group of runs
with identical settings, labelled like the table columns. Curves are the mean eval return over
seeds with a band of one sample std or a 95% bootstrap CI (``stats.mean_curve``); where fewer
seeds than the line's ``n`` reach a step the line is dotted. Each function returns a
:class:`PlotOutcome`: the files written and notes on what was left out. Panels and figures with
nothing to draw are not made.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .figures import (
    PlotOutcome,
    add_legend,
    file_stem,
    method_colours,
    panel_figure,
    save_figure,
    set_panel_title,
    steps_axis,
)
from .final import FinalSpec
from .grouping import (
    SUITE_LABELS,
    SWEEP_KEYS,
    GroupKey,
    RunGroup,
    main_methods,
    ordered_labels,
    paper_setting,
    setting_of,
    suite_sort_key,
    task_id_sort_key,
    variants_by_base,
)
from .paper import PaperNumbers
from .settings import describe_value, signature
from .stats import (
    DEFAULT_BOOTSTRAP_REPS,
    MIN_CI_SEEDS,
    Band,
    mean_curve,
    normalised_scores_by_suite,
    performance_profile,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes

# A line: its label and the group it draws. A panel: its title and its lines.
Line = tuple[str, RunGroup]
Panel = tuple[str, Sequence[Line]]
PROFILE_POINTS = 101
PARTIAL_NOTE = "curves: a dotted stretch is where fewer seeds than the line's n have reached"


class PlotKind(StrEnum):
    """Figures of ``minco plot``."""

    curves = "curves"
    ablation = "ablation"
    hparams = "hparams"
    conflict = "conflict"
    probe = "probe"
    profile = "profile"


@dataclass(frozen=True)
class CurveStyle:
    """How curves are drawn: the band (std or 95% CI), smoothing over evaluations, CI resamples."""

    band: Band = Band.std
    smooth: int = 1
    bootstrap_reps: int = DEFAULT_BOOTSTRAP_REPS

    def describe(self) -> str:
        """What the line and band are, for figure titles."""
        band = "± std" if self.band is Band.std else "95% CI"
        smoothing = f", smoothed over {self.smooth} evals" if self.smooth > 1 else ""
        return f"mean {band} over seeds{smoothing}"


def plot_learning_curves(groups: dict[GroupKey, RunGroup], out_dir: Path, style: CurveStyle) -> PlotOutcome:
    """One figure per suite, one panel per task, one line per group of a Table I method."""
    methods = set(main_methods(group.method for group in groups.values()))
    chosen = [group for group in groups.values() if group.method in methods]
    outcome = PlotOutcome()
    for suite in sorted({group.task.partition(":")[0] for group in chosen}, key=suite_sort_key):
        suite_groups = [group for group in chosen if group.task.startswith(f"{suite}:")]
        panels = _task_panels(suite_groups, panel_title=lambda task: task.partition(":")[2])
        title = f"{SUITE_LABELS.get(suite, suite)}: eval return ({style.describe()})"
        outcome.extend(_curve_figure(panels, title, out_dir, file_stem("curves", suite), style))
    return outcome


def plot_ablation_curves(groups: dict[GroupKey, RunGroup], out_dir: Path, style: CurveStyle) -> PlotOutcome:
    """Per paper method with variants: a panel per task the variants ran on, the method and its variants."""
    outcome = PlotOutcome()
    for base, variants in variants_by_base(group.method for group in groups.values()).items():
        tasks = {group.task for group in groups.values() if group.method in variants}
        chosen = [group for group in groups.values() if group.method in (base, *variants) and group.task in tasks]
        panels = _task_panels(chosen, panel_title=str)
        outcome.extend(_curve_figure(panels, f"Ablation of {base}", out_dir, file_stem("ablation", base), style))
    if not outcome.paths:
        outcome.notes.append("no ablation variants (e.g. minco-no-inv, repo-simsiam, dreamer-tvd) among the runs")
    return outcome


def _task_panels(chosen: Sequence[RunGroup], panel_title: Any) -> list[Panel]:
    """A panel per task, a line per group on it, in report order."""
    tasks = sorted({group.task for group in chosen}, key=task_id_sort_key)
    order = ordered_labels(chosen)
    return [
        (
            panel_title(task),
            sorted(
                ((group.label, group) for group in chosen if group.task == task), key=lambda line: order.index(line[0])
            ),
        )
        for task in tasks
    ]


def plot_hparam_sweeps(
    groups: dict[GroupKey, RunGroup], out_dir: Path, style: CurveStyle, paper: PaperNumbers | None = None
) -> PlotOutcome:
    """Per method and task with several (a, b, c): a panel per swept key, varying it around the base.

    The base is the group with the most runs (ties: the paper's Table II values, then the label).
    The panel of a key shows every group that matches the base in all other settings; keys that
    no such group varies get no panel.
    """
    by_cell: dict[tuple[str, str], list[RunGroup]] = defaultdict(list)
    for group in groups.values():
        by_cell[(group.method, group.task)].append(group)
    outcome = PlotOutcome()
    for (method, task), cell in sorted(by_cell.items(), key=lambda item: (item[0][0], task_id_sort_key(item[0][1]))):
        preferred = paper_setting(paper, task)
        base = min(cell, key=lambda group: (-len(group.runs), setting_of(group.runs[0]) != preferred, group.label))
        panels = [panel for key in SWEEP_KEYS if (panel := _sweep_panel(key, base, cell)) is not None]
        if panels:
            title = f"{method} on {task}: KL weight sweeps"
            stem = file_stem("hparams", method, task)
            outcome.extend(_curve_figure(panels, title, out_dir, stem, style, shared_legend=False))
    if not outcome.paths:
        outcome.notes.append("no method and task with runs that differ only in kl.a, kl.b or kl.c")
    return outcome


def _sweep_panel(key: str, base: RunGroup, cell: Sequence[RunGroup]) -> Panel | None:
    """The groups that differ from ``base`` in ``key`` alone, by increasing value; None if not swept."""
    others = _signature_without(base, key)
    swept = [group for group in cell if _signature_without(group, key) == others]
    if len(swept) < 2:
        return None
    swept.sort(key=lambda group: (group.runs[0].setting(key) is None, group.runs[0].setting(key) or 0))
    return key, [(describe_value(key, group.runs[0].setting(key)), group) for group in swept]


def _signature_without(group: RunGroup, key: str) -> tuple[tuple[str, str], ...]:
    return signature({name: value for name, value in group.runs[0].settings.items() if name != key})


def _curve_figure(
    panels: Sequence[Panel], title: str, out_dir: Path, stem: str, style: CurveStyle, shared_legend: bool = True
) -> PlotOutcome:
    """Draw mean curves with bands, a panel each; write PNG and PDF. Panels without lines are dropped.

    ``shared_legend``: one legend under all panels (the same groups everywhere), else one per
    panel (a sweep's labels differ from panel to panel).
    """
    panels = [(panel_title, lines) for panel_title, lines in panels if lines]
    if not panels:
        return PlotOutcome()
    legend_labels = _legend_labels(panels)
    figure, axes = panel_figure(len(panels), title, list(legend_labels.values()) if shared_legend else [])
    colours = method_colours(list(legend_labels))
    partial = False
    for axis, (panel_title, lines) in zip(axes, panels, strict=True):
        for label, group in lines:
            partial |= _draw_mean_curve(axis, group, legend_labels[label], colours[label], style)
        set_panel_title(axis, panel_title)
        steps_axis(axis)
        axis.set_ylabel("eval return", fontsize=9)
        if not shared_legend:
            axis.legend(fontsize=7, frameon=False)
    if shared_legend:
        add_legend(figure, axes)
    notes = [PARTIAL_NOTE] if partial else []
    if style.band is Band.ci:
        notes += few_seeds_notes([group for _, lines in panels for _, group in lines], f"{title}: 95% CI bands")
    return PlotOutcome(paths=save_figure(figure, out_dir, stem), notes=notes)


def few_seeds_notes(groups: Sequence[RunGroup], what: str) -> list[str]:
    """A warning naming the groups with fewer than :data:`MIN_CI_SEEDS` seeds, if any."""
    few = [f"{group.label} on {group.task} (n={group.seeds})" for group in groups if group.seeds < MIN_CI_SEEDS]
    return [f"warning: {what} rest on fewer than {MIN_CI_SEEDS} seeds for {', '.join(few)}"] if few else []


def _legend_labels(panels: Sequence[Panel]) -> dict[str, str]:
    """Each line's label with its seed count, ``minco (n=3)``, or the range over panels ``(n=2-3)``."""
    counts: dict[str, set[int]] = defaultdict(set)
    for _, lines in panels:
        for label, group in lines:
            counts[label].add(group.seeds)
    return {
        label: f"{label} (n={min(seeds)})" if len(seeds) == 1 else f"{label} (n={min(seeds)}-{max(seeds)})"
        for label, seeds in counts.items()
    }


def _draw_mean_curve(axis: Axes, group: RunGroup, label: str, colour: str, style: CurveStyle) -> bool:
    """Draw one group's mean line and band; True when part of it is dotted (fewer seeds)."""
    curve = mean_curve(group.runs, style.band, style.smooth, style.bootstrap_reps)
    if curve is None:
        return False
    full = curve.seeds == curve.seeds.max()
    marker = "o" if curve.env_steps.size == 1 else None
    axis.plot(
        curve.env_steps, np.where(full, curve.mean, np.nan), color=colour, linewidth=1.4, label=label, marker=marker
    )
    if not full.all():
        # The dotted stretch includes the neighbouring full points, so the line stays connected.
        near = ~full
        near[:-1] |= ~full[1:]
        near[1:] |= ~full[:-1]
        axis.plot(curve.env_steps, np.where(near, curve.mean, np.nan), color=colour, linewidth=1.2, linestyle=":")
    axis.fill_between(curve.env_steps, curve.low, curve.high, color=colour, alpha=0.2, linewidth=0)
    return not bool(full.all())


def plot_gradient_conflict(groups: dict[GroupKey, RunGroup], out_dir: Path) -> PlotOutcome:
    """Fig. 5: per task, the share of positive KL/representation gradient cosines per group.

    Each run's share is the fraction of its logged ``grad_cosine`` values above zero; bars are
    the mean over seeds with the sample std as error bar; the dashed line marks 50%.
    """
    with_cosines = {key: [run for run in group.runs if run.grad_cosines.size] for key, group in groups.items()}
    tasks = sorted({task for (_, task), logged in with_cosines.items() if logged}, key=task_id_sort_key)
    outcome = PlotOutcome()
    silent = {group.label: group for key, group in groups.items() if not with_cosines[key] and group.task in tasks}
    outcome.notes += [f"no grad_cosine from {label}: {no_cosine_reason(group)}" for label, group in silent.items()]
    if not tasks:
        outcome.notes.append("no run logged grad_cosine (turn on diagnostics.grad_cosine_every)")
        return outcome
    figure, axes = panel_figure(len(tasks), "Share of positive KL / representation gradient cosines", [])
    for axis, task in zip(axes, tasks, strict=True):
        on_task = [group for key, group in groups.items() if group.task == task and with_cosines[key]]
        labels = ordered_labels(on_task)
        shares = [
            [float(np.mean(run.grad_cosines > 0)) * 100 for run in with_cosines[(label, task)]] for label in labels
        ]
        _draw_share_bars(axis, labels, shares)
        set_panel_title(axis, task)
    outcome.paths = save_figure(figure, out_dir, "conflict")
    return outcome


def no_cosine_reason(group: RunGroup) -> str:
    """Why a group's runs logged no gradient cosine, from their settings."""
    run = group.runs[0]
    if not run.setting("diagnostics.grad_cosine_every"):
        return "the diagnostic was off (diagnostics.grad_cosine_every = 0)"
    if run.setting("loss.representation") == "none":
        return "it has no representation term (loss.representation = none), so there is no angle to take"
    free_nats = run.setting("kl.free_nats")
    if isinstance(free_nats, (int, float)) and free_nats > 0:
        return (
            f"its KL gradient is zero under free nats (kl.free_nats = {free_nats:g}: a KL below that is not "
            "penalised), so the cosine is undefined at every diagnostic step"
        )
    return "at every diagnostic step one of the two gradients was zero"


def _draw_share_bars(axis: Axes, labels: Sequence[str], shares: Sequence[Sequence[float]]) -> None:
    colours = method_colours(labels)
    means = [float(np.mean(values)) for values in shares]
    errors = [float(np.std(values, ddof=1)) if len(values) > 1 else 0.0 for values in shares]
    positions = np.arange(len(labels))
    axis.bar(positions, means, yerr=errors, color=[colours[label] for label in labels], capsize=3, width=0.6)
    for position, mean, error, values in zip(positions, means, errors, shares, strict=True):
        axis.text(float(position), min(mean + error + 2, 98), f"{mean:.0f}% (n={len(values)})", ha="center", fontsize=7)
    axis.axhline(50, color="black", linestyle="--", linewidth=0.8)
    # Bars are numbered on the axis and named in the legend-like caption, so long labels never overlap.
    axis.set_xticks(positions, [str(index + 1) for index in range(len(labels))], fontsize=8)
    axis.set_xlabel("\n".join(f"{index + 1}: {label}" for index, label in enumerate(labels)), fontsize=7)
    # Room around the bars so that a single method does not fill the panel.
    axis.set_xlim(-0.8, len(labels) - 0.2)
    axis.set_ylim(0, 105)
    axis.set_ylabel("positive cosines (%)", fontsize=9)


def plot_performance_profiles(
    groups: dict[GroupKey, RunGroup], out_dir: Path, spec: FinalSpec, bootstrap_reps: int = DEFAULT_BOOTSTRAP_REPS
) -> PlotOutcome:
    """Per suite: the share of runs whose normalised final score exceeds tau, with 95% CI bands.

    The tau axis spans the scores that occur (from 0 to the best run), not a fixed [0, 1].
    """
    scores = normalised_scores_by_suite(groups.values(), spec)
    if not scores:
        return PlotOutcome(notes=["no run with a normalised score (DMC or ManiSkill) to profile"])
    suites = sorted(scores, key=suite_sort_key)
    profiled = [group for group in groups.values() if group.label in scores.get(group.task.partition(":")[0], {})]
    figure, axes = panel_figure(len(suites), f"Performance profiles; {spec.describe()}", ordered_labels(profiled))
    for axis, suite in zip(axes, suites, strict=True):
        per_label = scores[suite]
        pooled = np.concatenate([values for per_task in per_label.values() for values in per_task.values()])
        top = max(float(pooled.max()), 1e-3) * 1.05
        thresholds = np.linspace(min(0.0, float(pooled.min())), top, PROFILE_POINTS)
        labels = [label for label in ordered_labels(profiled) if label in per_label]
        colours = method_colours(labels)
        for label in labels:
            profile = performance_profile(list(per_label[label].values()), thresholds, bootstrap_reps)
            axis.plot(profile.thresholds, profile.fraction, color=colours[label], label=label, linewidth=1.4)
            axis.fill_between(
                profile.thresholds, profile.low, profile.high, color=colours[label], alpha=0.2, linewidth=0
            )
        axis.set_xlim(thresholds[0], thresholds[-1])
        set_panel_title(axis, SUITE_LABELS.get(suite, suite))
        axis.set_xlabel("normalised score τ", fontsize=9)
        axis.set_ylabel("fraction of runs > τ", fontsize=9)
        axis.set_ylim(0, 1.02)
    add_legend(figure, axes)
    return PlotOutcome(
        paths=save_figure(figure, out_dir, "profile"), notes=few_seeds_notes(profiled, "performance profile CI bands")
    )
