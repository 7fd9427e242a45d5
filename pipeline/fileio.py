"""Safe output files: write to a temporary file beside the destination, rename when complete."""

from __future__ import annotations

import contextlib
import glob
import hashlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from pipeline.errors import PipelineError


def check_output_path(
    output: Path, *, inputs: tuple[Path, ...] = (), overwrite: bool = False
) -> None:
    """Refuse an output that is one of the inputs, or that exists without ``overwrite``."""
    out = Path(output)
    for inp in inputs:
        inp = Path(inp)
        if inp.exists() and out.exists() and os.path.samefile(inp, out):
            raise PipelineError(f"{out}: output path is the input file; choose another output")
        if out.resolve() == inp.resolve():
            raise PipelineError(f"{out}: output path is the input file; choose another output")
    if out.exists() and not overwrite:
        raise PipelineError(f"{out}: exists; pass --overwrite to replace it")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_parts(path: Path) -> list[Path]:
    """Remove the temporary files of ``path`` left by writers that were killed.

    Temporary files are ``.<name>.<pid>.<random>.part``; one whose process no longer exists
    can never be completed. Returns the files removed.
    """
    path = Path(path)
    prefix = f".{path.name}."
    removed = []
    for part in path.parent.glob(f"{glob.escape(prefix)}*.part"):
        pid = part.name[len(prefix):].split(".", 1)[0]
        if pid.isdigit() and not _pid_alive(int(pid)):
            with contextlib.suppress(OSError):
                part.unlink()
                removed.append(part)
    return removed


@contextlib.contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    An interrupted or failed write leaves ``path`` as it was (absent or the old complete file)
    and removes the temporary file. A writer killed outright (SIGKILL) cannot remove it: the
    next write of the same ``path`` does (:func:`remove_stale_parts`).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_parts(path)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{path.name}.{os.getpid()}.", suffix=".part", dir=path.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        # mkstemp creates 0600; give the file the mode a plain open() would (0666 & ~umask).
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
        fsync_directory(path.parent)
    finally:
        if tmp.exists():
            tmp.unlink()


def fsync_directory(directory: Path) -> None:
    """Flush a directory's entries to disk, so a file renamed into it survives a power cut.

    fsync of the file makes its bytes durable, not its name: until the directory itself is
    synced, a crash can leave the old file (or none) under the name. POSIX only: where a
    directory cannot be opened or synced (Windows, some network file systems) this does
    nothing, as the rename itself is all such systems offer.
    """
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
