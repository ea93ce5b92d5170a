"""How every command reports an error: one ``error: ...`` line on stderr."""

from __future__ import annotations

from rich.console import Console
from rich.markup import escape


def print_error(message: str) -> None:
    """Print ``error: MESSAGE`` on stderr, not wrapped at the console's width.

    A path or setting in the message then stays whole where the output is piped or logged (rich
    would otherwise break it at 80 columns); a terminal still wraps the line for display.
    """
    Console(stderr=True, soft_wrap=True).print(f"[red]error:[/red] {escape(message)}", highlight=False)
