"""A read-only install (issue 32): the package copied into a directory the user running the CLI
cannot write, a home directory it cannot write either, no ``NUMBA_CACHE_DIR``. numba can then
cache the kernels neither beside their source nor in the user's cache directory; the CLI must
still work, caching them in a private directory under the temporary directory
(pipeline/core/jitcache.py).

As root every directory is writable, so the CLI then runs as user nobody (setpriv), as in
``test_read_only_output_directory``; otherwise as this user, with the copy made read-only.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from support.cli_subprocess import unprivileged_prefix

REPO = Path(__file__).resolve().parents[2]


def test_read_only_install_runs_and_caches_elsewhere() -> None:
    prefix = unprivileged_prefix()
    # Not below pytest's own temporary directory, which is 0700: user nobody must reach it.
    base = Path(tempfile.mkdtemp(prefix="pipeline-ro-install-"))
    site, work, tmp, home = (base / n for n in ("site", "work", "tmp", "home"))
    shutil.copytree(REPO / "pipeline", site / "pipeline",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for d in (work, tmp, home):
        d.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(HOME=str(home), XDG_CACHE_HOME=str(home / ".cache"), TMPDIR=str(tmp),
               PYTHONPATH=str(site), PYTHONDONTWRITEBYTECODE="1")
    try:
        for dirpath, _dirnames, filenames in os.walk(site):
            for name in filenames:
                os.chmod(Path(dirpath) / name, 0o444)
            os.chmod(dirpath, 0o555)
        base.chmod(0o755)
        home.chmod(0o555)
        work.chmod(0o777)
        tmp.chmod(0o1777)
        probe = subprocess.run([*prefix, sys.executable, "-c", "import pipeline; "
                                "print(pipeline.__file__)"], cwd=work, env=env,
                               capture_output=True, text=True)
        if prefix and probe.returncode != 0:
            pytest.skip("user nobody cannot run this checkout's interpreter: "
                        f"{probe.stderr.strip()[-200:]}")
        assert probe.stdout.strip() == str(site / "pipeline" / "__init__.py"), probe
        for argv in (("simulate", "s.bin", "--duration-s", "2"), ("ingest", "s.bin", "-o",
                                                                   "s.mcap")):
            # ingest runs a kernel (the frames' CRC), whose cache is written.
            proc = subprocess.run([*prefix, sys.executable, "-m", "pipeline", *argv, "-q"],
                                  cwd=work, env=env, capture_output=True, text=True,
                                  timeout=300)
            assert proc.returncode == 0 and proc.stderr == "", proc.stderr
        assert (work / "s.mcap").is_file()
        cache = tmp / f"pipeline-numba-cache-{65534 if prefix else os.getuid()}"
        assert any(p.suffix == ".nbi" for p in cache.rglob("*")), "no kernel was cached"
        assert not list(site.rglob("*.nbi")) and not list(home.rglob("*"))
    finally:
        for dirpath, _dirnames, _filenames in os.walk(base):
            os.chmod(dirpath, 0o755)
        shutil.rmtree(base)
