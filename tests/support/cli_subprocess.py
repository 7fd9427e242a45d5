"""The real ``pipeline`` command line in a subprocess (``python -m pipeline``), as a user runs it,
for the end-to-end tests; output captured as text."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest


def pipeline_cli(*args: str, timeout_s: float = 600.0) -> subprocess.CompletedProcess:
    """``python -m pipeline ARGS`` with this interpreter; stdout and stderr captured."""
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True,
                          text=True, timeout=timeout_s)


def unprivileged_prefix() -> tuple[str, ...]:
    """The command prefix that runs a process as a user without rights to the files made
    here: none for a user that is not root; as root, user nobody through ``setpriv`` (as root
    every directory is writable). The test is skipped as root without ``setpriv``."""
    if os.geteuid() != 0:
        return ()
    if shutil.which("setpriv") is None:
        pytest.skip("running as root without setpriv: no directory is read-only")
    return ("setpriv", "--reuid=65534", "--regid=65534", "--clear-groups")


def assert_one_line_error(args: list[str], *words: str) -> None:
    """``pipeline ARGS`` is refused as a usage error: exit 2, nothing on stdout, one line on
    stderr starting ``pipeline: error:`` that holds each of ``words``, no traceback."""
    done = pipeline_cli(*args)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and lines[0].startswith("pipeline: error:"), done.stderr
    assert "Traceback" not in done.stderr and done.stdout == ""
    for word in words:
        assert word in lines[0], lines[0]


def assert_inspect_shows_source(archive: Path, *parts: str) -> str:
    """``pipeline inspect ARCHIVE`` succeeds and its ``source`` line holds each of ``parts``
    (``format=ros2-bag``, ...): its whole output."""
    shown = pipeline_cli("inspect", str(archive))
    assert shown.returncode == 0, shown.stderr
    source = next(ln for ln in shown.stdout.splitlines() if ln.startswith("source"))
    for part in parts:
        assert part in source, source
    return shown.stdout
