"""Notes: one line for the user about something done or found that is not an error (a stale
temporary file removed, a session file under a name that is not read). The library only
hands them on; the CLI shows them on stderr as ``pipeline: note: ...`` (:func:`show_notes_with`),
and without it (a program calling a stage) they go nowhere."""

from __future__ import annotations

from collections.abc import Callable

_sinks: list[Callable[[str], None]] = []


def note(text: str) -> None:
    """Hand one line to whoever shows notes (nobody unless :func:`show_notes_with` was called)."""
    for sink in _sinks:
        sink(text)


def show_notes_with(sink: Callable[[str], None]) -> None:
    """From now on, every note of this process goes to ``sink`` (one line each)."""
    _sinks.append(sink)
