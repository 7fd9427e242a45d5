"""The one error type for bad user input; the CLI prints it as one line and exits non-zero."""

from __future__ import annotations


class PipelineError(Exception):
    """A user error: bad input file, bad option, a record the method cannot use.

    The message names the file, the byte offset or line, the field and what was expected.
    """

    exit_code: int = 2

    def __init__(self, message: str, *, exit_code: int | None = None) -> None:
        super().__init__(message)
        if exit_code is not None:
            self.exit_code = exit_code


class DumpFormatError(PipelineError):
    """A dump that cannot be read as any of the unit's dump forms."""


class ArchiveError(PipelineError):
    """An MCAP archive that is not ours, is damaged, or lacks what a stage needs."""
