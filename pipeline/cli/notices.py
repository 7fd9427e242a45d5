"""Where the notes of a command go (:mod:`pipeline.core.notes`): one line each on stderr,
``pipeline: note: ...``, so they never mix with what a command prints on stdout (``--json``)."""

from __future__ import annotations

import sys

from pipeline.core.notes import show_notes_with


def _to_stderr(text: str) -> None:
    print(f"pipeline: note: {' '.join(text.split())}", file=sys.stderr)


def show_notes_on_stderr() -> None:
    """Send this process's notes to stderr."""
    show_notes_with(_to_stderr)
