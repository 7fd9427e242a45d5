"""Session files beside a dump under a name that is not read, named in one note.

The session file of a dump is ``DUMP.session.toml`` (``u1.bin`` -> ``u1.bin.session.toml``,
:func:`pipeline.core.session.default_session_path`). ``u1.session.toml`` or ``u1.toml`` beside
``u1.bin`` look like one but are not read, and the unit is then processed without its session
(no latitude, no serial); a note names the file found and the name that would be read.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.core.notes import note
from pipeline.core.session import default_session_path
from pipeline.core.vocabulary import SESSION_SUFFIX

#: Suffixes after the dump's stem that look like its session file but are not read.
NEAR_MISS_SUFFIXES = (SESSION_SUFFIX, ".toml")


def misnamed_session_files(dump: Path) -> list[Path]:
    """The files beside ``dump`` named like its session file but not read (``STEM.session.toml``,
    ``STEM.toml``), when the one that is read (``DUMP.session.toml``) is absent."""
    dump = Path(dump)
    if default_session_path(dump).exists():
        return []
    return [p for p in (dump.with_name(dump.stem + s) for s in NEAR_MISS_SUFFIXES)
            if p != dump and p.is_file()]


def note_misnamed_session_files(dump: Path, given: Path | None = None) -> None:
    """One note per file of :func:`misnamed_session_files` (except ``given``, a session file
    the user named), with the name that would be read."""
    for path in misnamed_session_files(dump):
        if given is not None and path.resolve() == Path(given).resolve():
            continue
        note(f"{path} is not read as the session of {Path(dump).name}: a dump's session file "
             f"is named {default_session_path(dump).name} (rename it, or pass --session {path})")
