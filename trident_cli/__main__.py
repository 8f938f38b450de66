"""``python -m trident_cli``: the same as the ``trident`` command."""

from trident_cli.cli import main

main()
