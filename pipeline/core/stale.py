"""Temporary output files that can never be completed, and their removal.

Every output is written to a temporary file beside it (:func:`pipeline.core.fileio.atomic_output`)
named ``.<name>.<pid>@<host>.<random>.part``: the process that writes it and the machine it runs
on. A writer killed outright (SIGKILL, a power cut) cannot remove its file; the next command
that writes into the same directory removes every such file whose process is gone, if it was on
this machine, and says so in one note line (:mod:`pipeline.core.notes`). A file of a live
process, or of another machine (a shared directory), is never touched; so is a name without the
host (an older version's), which says nothing of the machine.
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
from pathlib import Path

from pipeline.core.notes import note

PART_SUFFIX = ".part"


def _host_tag() -> str:
    """This machine's short host name as it goes into a file name (letters, digits, ``-``)."""
    name = socket.gethostname().split(".", 1)[0]
    return re.sub(r"[^A-Za-z0-9-]", "-", name) or "host"


#: This machine in the names of temporary files.
HOST_TAG = _host_tag()


def temp_prefix(path: Path) -> str:
    """The start of the name of a temporary file of ``path`` written by this process;
    ``tempfile.mkstemp`` adds the random part and :data:`PART_SUFFIX`."""
    return f".{Path(path).name}.{os.getpid()}@{HOST_TAG}."


def owner(part: Path) -> tuple[int, str] | None:
    """(pid, host) of the writer of temporary file ``part``, None if its name does not say
    both (not one of ours, or an older name without the host)."""
    name = Path(part).name
    if not (name.startswith(".") and name.endswith(PART_SUFFIX)):
        return None
    fields = name[:-len(PART_SUFFIX)].rsplit(".", 2)
    if len(fields) != 3:
        return None
    pid, _, host = fields[1].partition("@")
    if not (pid.isdigit() and host):
        return None
    return int(pid), host


def pid_alive(pid: int) -> bool:
    """True while process ``pid`` exists on this machine (also when it is another user's)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return True  # cannot tell: keep the file
    return True


def is_stale(part: Path) -> bool:
    """True for a temporary file of a process of this machine that no longer exists."""
    found = owner(part)
    return found is not None and found[1] == HOST_TAG and not pid_alive(found[0])


def remove_stale(directory: Path) -> list[Path]:
    """Remove the stale temporary files in ``directory`` (:func:`is_stale`) and say so in one
    note; return the files removed (none if the directory cannot be read)."""
    directory = Path(directory)
    removed = []
    with contextlib.suppress(OSError):
        for part in directory.glob(f".*{PART_SUFFIX}"):
            if is_stale(part):
                try:
                    part.unlink()
                except OSError:  # another command was first, or it may not be removed
                    continue
                removed.append(part)
    if removed:
        names = ", ".join(p.name for p in removed[:3]) + (", ..." if len(removed) > 3 else "")
        note(f"removed {len(removed)} temporary file(s) of killed runs in {directory}: {names}")
    return removed
