"""Paper-style reports over a results root: tables (``minco table``) and figures (``minco plot``).

Modules, one responsibility each: ``load`` reads run directories, ``paper`` the paper's numbers,
``grouping`` decides which runs form a cell, ``final`` defines a run's final return, ``stats``
computes seed statistics and bootstrap aggregates, ``table`` builds the tables, ``render``
formats them, ``figures``/``plots``/``probe`` draw the figures, ``api`` ties it together.
"""

from .api import PlotReport, TableReport, open_results, plot_report, select_task, table_report
from .final import DEFAULT_LAST_K, FinalSpec, final_value
from .load import Results, ResultsNotFoundError, Run, SkippedRun, load_results
from .plots import PlotKind
from .probe import ProbeUnavailableError, draw_probe_strip, write_probe_gif
from .render import TableFormat, render_text, to_rich

__all__ = [
    "DEFAULT_LAST_K",
    "FinalSpec",
    "PlotKind",
    "PlotReport",
    "ProbeUnavailableError",
    "Results",
    "ResultsNotFoundError",
    "Run",
    "SkippedRun",
    "TableFormat",
    "TableReport",
    "draw_probe_strip",
    "final_value",
    "load_results",
    "open_results",
    "plot_report",
    "render_text",
    "select_task",
    "table_report",
    "to_rich",
    "write_probe_gif",
]
