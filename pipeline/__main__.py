"""``python -m pipeline``: the same command-line interface as the ``pipeline`` script."""

from pipeline.cli.app import main

main()
