"""Where numba keeps the compiled kernels (``cache=True``) when the installed package is
read-only.

numba writes a kernel's cache beside its source (``__pycache__``), else in the user's cache
directory (``~/.cache/numba``); where it can write neither (a read-only install run by a user
without a writable home: a container, a service account) it raises at import, so every command
would end in a traceback. :func:`choose_numba_cache` runs before the first kernel is defined
(``pipeline/__init__.py``) and, only in that case and when ``NUMBA_CACHE_DIR`` is not set, points
numba to a directory of this user under the temporary directory, or, if there is none it may
use safely, turns the cache off: the kernels are then compiled in every process, which is slower
to start and gives the same results.
"""

from __future__ import annotations

import contextlib
import os
import stat
import sys
import tempfile
from pathlib import Path

#: What :func:`choose_numba_cache` chose, one of these.
CHOICES = ("given", "beside the package", "user cache", "temporary", "none")


def _writable(directory: Path) -> bool:
    """True if this process can create ``directory`` (if missing) and a file in it, the test
    numba makes of a cache directory."""
    try:
        os.makedirs(directory, exist_ok=True)
        tempfile.TemporaryFile(dir=directory).close()
    except OSError:
        return False
    return True


def _source_dirs(package_dir: Path) -> list[str]:
    """The package's folders (``__pycache__`` and data folders without sources left out)."""
    out = []
    for root, dirs, files in os.walk(package_dir):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        if any(f.endswith(".py") for f in files):
            out.append(root)
    return out


def _may_write_beside(source_dir: Path) -> bool:
    """True if this process may create files in ``source_dir/__pycache__`` (or create that
    directory): asked of the file system's permissions, without writing, because it is asked
    at every import of the package, for each of its folders."""
    cache = source_dir / "__pycache__"
    target = cache if cache.is_dir() else source_dir
    return os.access(target, os.W_OK | os.X_OK)


def _numba_user_cache_dir() -> Path:
    """numba's own user-wide cache directory (``$XDG_CACHE_HOME/numba``, ``~/.cache/numba``
    on Linux)."""
    from numba.misc.appdirs import AppDirs

    return Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)


def _private_temporary_dir() -> Path | None:
    """A directory under the temporary directory that only this user can write, None if
    there is none (the name is taken by another user, or nothing can be written)."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    path = Path(tempfile.gettempdir()) / f"pipeline-numba-cache-{uid}"
    with contextlib.suppress(OSError):
        path.mkdir(mode=0o700, exist_ok=True)
        st = path.lstat()
        # Another user's directory of that name could hold cache files crafted to run code.
        if stat.S_ISDIR(st.st_mode) and st.st_uid == uid and not st.st_mode & 0o022 \
                and _writable(path):
            return path
    return None


def _set_cache_dir(path: Path) -> None:
    os.environ["NUMBA_CACHE_DIR"] = str(path)
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba read its settings already
        config.CACHE_DIR = str(path)  # type: ignore[attr-defined]


def _disable_cache() -> None:
    from numba.core.dispatcher import Dispatcher

    Dispatcher.enable_caching = lambda self: None  # type: ignore[method-assign]


def choose_numba_cache(package_dir: Path | None = None) -> str:
    """Make sure numba can cache the kernels of ``package_dir`` (default: this package) or
    does not try to; returns which of :data:`CHOICES` applies."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return "given"
    package_dir = Path(package_dir or Path(__file__).resolve().parents[1])
    if all(_may_write_beside(Path(d)) for d in _source_dirs(package_dir)):
        return "beside the package"
    if _writable(_numba_user_cache_dir()):
        return "user cache"
    private = _private_temporary_dir()
    if private is not None:
        _set_cache_dir(private)
        return "temporary"
    _disable_cache()
    return "none"
