"""Safe output files: write to a temporary file beside the destination, rename when complete."""

from __future__ import annotations

import contextlib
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


@contextlib.contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    An interrupted or failed write leaves ``path`` as it was (absent or the old complete file)
    and removes the temporary file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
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
    finally:
        if tmp.exists():
            tmp.unlink()


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
