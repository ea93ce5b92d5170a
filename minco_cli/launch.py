"""The ``minco`` console script: choose the allocator first, then load and run the CLI.

Training commands restart once with tcmalloc (:mod:`minco_cli.allocator`). The restart happens here,
before :mod:`minco_cli.cli` and its command modules are imported (about a second on a slow CPU),
so that a restarted command pays for those imports once, not twice.
"""

from __future__ import annotations

import sys

# commands that train (themselves or through workers, which inherit the environment)
TRAINING_COMMANDS = frozenset({"train", "run", "ablate", "bench"})


def main() -> None:
    """Run ``minco``: a training command restarts with tcmalloc where installed, then the CLI runs."""
    if len(sys.argv) > 1 and sys.argv[1] in TRAINING_COMMANDS:
        from minco_cli import allocator

        allocator.reexec_with_preferred_allocator()
    from minco_cli.cli import app

    app()
