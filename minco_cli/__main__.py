"""``python -m minco_cli``: the ``minco`` command."""

from minco_cli.launch import main

main()
