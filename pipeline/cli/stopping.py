"""How a stopped command ends: Ctrl-C, SIGTERM and SIGHUP (:mod:`pipeline.core.signals`) give
one line on stderr and the shell's exit code for that signal (130, 143, 129)."""

from __future__ import annotations

import sys

from pipeline.core import signals
from pipeline.core.errors import EXIT_INTERRUPTED


def stopped_exit_code(code: int) -> int:
    """The exit code of a command that ended with ``code``: ``128 + signum`` and one line on
    stderr if a stop signal came, one line for Ctrl-C (``code`` 130: typer turns a
    KeyboardInterrupt into exit code 130), else ``code`` as it is."""
    if signals.received() is not None:
        stopped = signals.Stopped(signals.received() or 0)
        print(f"pipeline: stopped by {stopped.name}", file=sys.stderr)
        return stopped.exit_code
    if code == EXIT_INTERRUPTED:
        print("pipeline: interrupted", file=sys.stderr)
    return code
