"""The one error type for bad user input; the CLI prints it as one line and exits non-zero."""

from __future__ import annotations

from pathlib import Path

#: Exit codes of the ``pipeline`` command (README "Exit codes").
EXIT_OK = 0
#: The calibration could not be made from the record (the unit moved, too short a record,
#: gaps with --gaps refuse, ...), or a row of ``pipeline batch`` failed.
EXIT_FAILED = 1
#: A bad input: a file that cannot be read or written, a wrong kind of file, a bad option.
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class PipelineError(Exception):
    """A user error: bad input file, bad option, a record the method cannot use.

    The message names the file, the byte offset or line, the field and what was expected.
    ``field``: the name of the option's field the error is about (``"gaps"`` of
    ``ProcessOptions``, ``"latitude_deg"`` of the session), spelled so in the message; the CLI
    shows it as the flag that sets it (``--gaps``), a Python caller reads it here.
    """

    exit_code: int = EXIT_USAGE
    field: str | None = None

    def __init__(self, message: str, *, exit_code: int | None = None,
                 field: str | None = None) -> None:
        super().__init__(message)
        if exit_code is not None:
            self.exit_code = exit_code
        self.field = field


class DumpFormatError(PipelineError):
    """A dump that cannot be read as any of the unit's dump forms."""


class ArchiveError(PipelineError):
    """An MCAP archive that is not ours, is damaged, or lacks what a stage needs."""


class CalibrationError(PipelineError):
    """The record is readable but the calibration cannot be made from it (exit code 1)."""

    exit_code = EXIT_FAILED


def os_error_message(exc: OSError, path: Path | str | None = None, *,
                     own_path: bool = True) -> str:
    """One line for an OSError: the path (``path`` if given, else the error's own) and the
    operating system's reason, e.g. ``out/a.mcap: Permission denied``; ``own_path`` False
    leaves out the error's own paths (a temporary file the user never named)."""
    where = str(path) if path is not None else str(exc.filename or "")
    reason = exc.strerror or str(exc)
    if not own_path:
        return f"{where}: {reason}"
    if path is not None and exc.filename not in (None, str(path)):
        reason += f" ({exc.filename})"
    if exc.filename2 is not None:
        reason += f" -> {exc.filename2}"
    return f"{where}: {reason}" if where else reason
