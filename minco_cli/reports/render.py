"""Render :class:`GridTable` objects as a terminal table (rich), Markdown, LaTeX or CSV.

Every format shows the same cells: ``mean ± std (n)`` with ``n`` the seed count, the best of a
row in bold, ``~`` before approximate values, ``†`` after cells with unfinished runs, and a
missing-cell mark. CSV is long (one line per cell) so that any CSV reader gets the numbers back.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum

from rich.markup import escape as rich_escape
from rich.table import Table

from .grid import Cell, GridTable, IntervalCell, TextCell

CSV_FIELDS = (
    "table",
    "group",
    "row",
    "column",
    "kind",
    "value",
    "std",
    "ci_low",
    "ci_high",
    "seeds",
    "best",
    "approximate",
    "partial",
    "text",
)


class TableFormat(StrEnum):
    """Output formats of ``minco table``."""

    terminal = "terminal"
    markdown = "markdown"
    latex = "latex"
    csv = "csv"


@dataclass(frozen=True)
class CellStyle:
    """How one format writes the pieces of a cell."""

    escape: Callable[[str], str]
    bold: Callable[[str], str]
    plus_minus: str
    missing: str
    approximate: str
    partial: str
    seeds: Callable[[int], str]


_LATEX_SPECIALS = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "^": r"\textasciicircum{}",
    "~": r"$\sim$",
    "±": r"$\pm$",
    "—": "--",
    "†": r"$^\dagger$",
}


def latex_escape(text: str) -> str:
    """Escape LaTeX's special characters and map the few non-ASCII marks the reports use."""
    return "".join(_LATEX_SPECIALS.get(character, character) for character in text)


TERMINAL_STYLE = CellStyle(
    escape=rich_escape,
    bold=lambda text: f"[bold]{text}[/bold]",
    plus_minus=" ± ",
    missing="—",
    approximate="~",
    partial="†",
    seeds=lambda count: f" ({count})",
)
# markdown shows the same marks as the terminal; only escaping and bold differ
MARKDOWN_STYLE = dataclasses.replace(
    TERMINAL_STYLE,
    escape=lambda text: text.replace("|", "\\|"),
    bold=lambda text: f"**{text}**",
)
LATEX_STYLE = CellStyle(
    escape=latex_escape,
    bold=lambda text: rf"\textbf{{{text}}}",
    plus_minus=r" $\pm$ ",
    missing="--",
    approximate=r"$\sim$",
    partial=r"$^\dagger$",
    seeds=lambda count: rf" {{\scriptsize ({count})}}",
)


def format_cell(cell: Cell, style: CellStyle) -> str:
    """One cell's text in a format."""
    if cell is None:
        return style.missing
    if isinstance(cell, TextCell):
        return style.escape(cell.text)
    if isinstance(cell, IntervalCell):
        decimals = _decimals(cell.point)
        point = f"{cell.point:.{decimals}f}"
        return f"{style.bold(point) if cell.best else point} [{cell.low:.{decimals}f}, {cell.high:.{decimals}f}]"
    decimals = _decimals(cell.mean)
    main = f"{cell.mean:.{decimals}f}"
    if cell.std is not None:
        main += f"{style.plus_minus}{cell.std:.{decimals}f}"
    text = style.bold(main) if cell.best else main
    if cell.approximate:
        text = style.approximate + text
    if cell.seeds is not None:
        text += style.seeds(cell.seeds)
    if cell.partial:
        text += style.partial
    return text


def _decimals(value: float) -> int:
    """Whole numbers from 10 up (episode returns: 921, 24); decimals below (9.21, 0.921)."""
    magnitude = abs(value)
    if not math.isfinite(magnitude) or magnitude >= 10:
        return 0
    return 2 if magnitude >= 1 else 3


def _header_labels(table: GridTable) -> list[str]:
    return [
        f"{group.label} / {column}" if group.label else column for group in table.groups for column in group.columns
    ]


def to_rich(table: GridTable) -> Table:
    """A rich table (two-line headers: group, then column), the notes as its caption."""
    rich_table = Table(
        title=rich_escape(table.title),
        caption="\n".join(rich_escape(note) for note in table.notes) or None,
        caption_justify="left",
        show_lines=False,
    )
    rich_table.add_column(rich_escape(table.row_header), style="bold")
    for group in table.groups:
        for position, column in enumerate(group.columns):
            # the group's name heads its first column only, so a group reads as one block
            group_line = group.label if position == 0 else ""
            header = f"{group_line}\n{column}" if group.label else column
            rich_table.add_column(rich_escape(header), justify="right")
    for label, cells in table.rows:
        rich_table.add_row(rich_escape(label), *(format_cell(cell, TERMINAL_STYLE) for cell in cells))
    return rich_table


def render_markdown(tables: Sequence[GridTable]) -> str:
    """Each table as a heading, a pipe table, and its notes as a list."""
    blocks = []
    for table in tables:
        escape = MARKDOWN_STYLE.escape
        header = [escape(table.row_header)] + [escape(label) for label in _header_labels(table)]
        lines = [f"### {table.title}", "", _pipe_row(header), _pipe_row(["---"] + ["---:"] * table.column_count)]
        lines += [
            _pipe_row([escape(label)] + [format_cell(cell, MARKDOWN_STYLE) for cell in cells])
            for label, cells in table.rows
        ]
        if table.notes:
            lines += [""] + [f"- {escape(note)}" for note in table.notes]
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


def _pipe_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def render_latex(tables: Sequence[GridTable]) -> str:
    """Each table as a booktabs ``tabular`` (needs ``\\usepackage{booktabs}``), notes below it."""
    blocks = []
    for table in tables:
        spec = "l" + "".join("c" * len(group.columns) for group in table.groups)
        lines = [f"% {latex_escape(table.title)}", rf"\begin{{tabular}}{{{spec}}}", r"\toprule"]
        if any(group.label for group in table.groups):
            lines += _latex_group_header(table)
        header = [latex_escape(table.row_header)] + [latex_escape(c) for group in table.groups for c in group.columns]
        lines += [" & ".join(header) + r" \\", r"\midrule"]
        lines += [
            " & ".join([latex_escape(label)] + [format_cell(cell, LATEX_STYLE) for cell in cells]) + r" \\"
            for label, cells in table.rows
        ]
        lines += [r"\bottomrule", r"\end{tabular}"]
        if table.notes:
            lines += [r"\par\smallskip", r"{\footnotesize"] + [latex_escape(note) + r"\par" for note in table.notes]
            lines += ["}"]
        blocks.append("\n".join(lines))
    return "% minco table: needs \\usepackage{booktabs}\n" + "\n\\bigskip\n\n".join(blocks) + "\n"


def _latex_group_header(table: GridTable) -> list[str]:
    """The ``\\multicolumn`` line over column groups and its ``\\cmidrule`` underlines."""
    cells, rules, first = [""], [], 2
    for group in table.groups:
        width = len(group.columns)
        cells.append(rf"\multicolumn{{{width}}}{{c}}{{{latex_escape(group.label)}}}")
        if group.label:
            rules.append(rf"\cmidrule(lr){{{first}-{first + width - 1}}}")
        first += width
    return [" & ".join(cells) + r" \\", "".join(rules)]


def render_csv(tables: Sequence[GridTable]) -> str:
    """One CSV line per cell (missing cells included, ``kind = missing``), header first."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_FIELDS, lineterminator="\n")
    writer.writeheader()
    for table in tables:
        positions = [(group.label, column) for group in table.groups for column in group.columns]
        for label, cells in table.rows:
            for (group, column), cell in zip(positions, cells, strict=True):
                writer.writerow(
                    {"table": table.name, "group": group, "row": label, "column": column, **_csv_values(cell)}
                )
    return buffer.getvalue()


def _csv_values(cell: Cell) -> dict[str, object]:
    if cell is None:
        return {"kind": "missing"}
    if isinstance(cell, TextCell):
        return {"kind": "text", "text": cell.text}
    if isinstance(cell, IntervalCell):
        return {"kind": "interval", "value": cell.point, "ci_low": cell.low, "ci_high": cell.high, "best": cell.best}
    return {
        "kind": "stat",
        "value": cell.mean,
        "std": "" if cell.std is None else cell.std,
        "seeds": "" if cell.seeds is None else cell.seeds,
        "best": cell.best,
        "approximate": cell.approximate,
        "partial": cell.partial,
    }


def render_text(tables: Sequence[GridTable], table_format: TableFormat) -> str:
    """Markdown, LaTeX or CSV text for the tables (the terminal format goes through :func:`to_rich`)."""
    renderers = {TableFormat.markdown: render_markdown, TableFormat.latex: render_latex, TableFormat.csv: render_csv}
    if table_format not in renderers:
        raise ValueError(f"{table_format.value} is not a text format; use to_rich()")
    return renderers[table_format](tables)
