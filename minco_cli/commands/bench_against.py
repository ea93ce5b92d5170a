"""``minco bench trainer --against PATH``: the printed comparison with the authors' code."""

from __future__ import annotations

import platform
from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.table import Table

# wide enough for the table in logs and CI, where rich would otherwise fold it to 80 columns
console = Console(width=120)


def bench_against(
    path: Path,
    methods: list[str],
    precisions: list[str],
    allocators: list[str],
    rounds: int,
    threads: int,
    device: str,
) -> None:
    """Time the authors' MInCo and this project's presets side by side and print the ratios."""
    import torch  # the workers import it too; the parent reads its version and build

    from minco_cli.trainer.bench_against import compare, default_contenders
    from minco_cli.trainer.bench_floor import MatmulRateSampler

    contenders = list(default_contenders(methods, precisions, allocators))
    console.print(
        f"{len(contenders)} trainers, {rounds} interleaved rounds of one gradient step each (batch 50 x 50), "
        f"{threads} threads, device {device}; building them one at a time first ...",
        highlight=False,
    )
    sampler = MatmulRateSampler(device, sorted({contender.precision for contender in contenders}), threads)

    def after_round(done: int) -> None:
        sampler.sample()  # while the workers wait: the machine's speed in this round
        console.print(f"round {done}/{rounds} done")

    results = compare(contenders, path, rounds, threads, device, on_round=after_round)
    rates = sampler.rates()
    authors = {result.contender.allocator: result.median for result in results if result.contender.code == "authors"}
    table = Table(title=f"Gradient step, batch 50 x 50: medians of {rounds} interleaved rounds")
    columns = ("trainer", "allocator", "dtype", "s / step (median)", "min - max", "x authors (system)", "x authors (same allocator)",
               "GFLOP / step", "x floor*")
    for column in columns:
        table.add_column(column, justify="right" if column.startswith(("s /", "x ", "min", "GFLOP")) else "left")
    for result in results:
        contender = result.contender
        same = authors.get(contender.allocator)
        table.add_row(
            escape(contender.name),
            contender.allocator,
            "float32" if contender.code == "authors" or contender.precision == "fp32" else contender.precision,
            f"{result.median:.2f}",
            f"{min(result.seconds):.2f} - {max(result.seconds):.2f}",
            f"{authors['system'] / result.median:.2f}" if "system" in authors else "-",
            f"{same / result.median:.2f}" if same is not None else "-",
            f"{result.gflop:,.0f}" if result.gflop is not None else "-",
            f"{result.median / rates.floor_seconds(result.gflop, contender.precision):.2f}" if result.gflop else "-",
        )
    console.print(table)
    console.print(
        f"* the median step over its floor, the time its matmul and convolution GFLOP (counted on the warm-up step) take at "
        f"this machine's matmul rate, sampled after every round: {rates.summary}",
        highlight=False,
    )
    console.print(
        f"torch {torch.__version__} ({'CUDA ' + str(torch.version.cuda) if torch.version.cuda else 'CPU build'}), "
        f"{threads} threads, {platform.processor() or platform.machine()}, device {device}",
        highlight=False,
    )
    best_authors = min(authors.values()) if authors else None
    for result in results:
        if result.contender.code != "minco" or "system" not in authors or best_authors is None:
            continue
        console.print(
            f"ratio {escape(result.contender.label)}: {authors['system'] / result.median:.1f}x the authors as users "
            f"run them (system malloc), {best_authors / result.median:.1f}x their fastest allocator",
            highlight=False,
        )
