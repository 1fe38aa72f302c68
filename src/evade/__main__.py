"""``python -m evade``: the command line of :mod:`evade.cli`."""

from .cli import main

main()
