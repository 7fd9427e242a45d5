"""The real ``pipeline`` command line in a subprocess (``python -m pipeline``), as a user runs it,
for the end-to-end tests; output captured as text."""

from __future__ import annotations

import subprocess
import sys


def pipeline_cli(*args: str, timeout_s: float = 600.0) -> subprocess.CompletedProcess:
    """``python -m pipeline ARGS`` with this interpreter; stdout and stderr captured."""
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True,
                          text=True, timeout=timeout_s)
