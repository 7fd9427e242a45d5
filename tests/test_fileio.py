"""Safe outputs: temporary file and rename; leftovers of killed writers are cleared."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from pipeline.fileio import atomic_output, remove_stale_parts


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_failed_write_leaves_old_file_and_no_temporary(tmp_path) -> None:
    out = tmp_path / "a.mcap"
    out.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_output(out) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("interrupted")
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap"]


def test_stale_parts_of_dead_writers_are_removed_live_ones_kept(tmp_path) -> None:
    out = tmp_path / "a.mcap"
    dead = tmp_path / f".a.mcap.{_dead_pid()}.x1.part"
    live = tmp_path / f".a.mcap.{os.getpid()}.x2.part"
    other = tmp_path / f".b.mcap.{_dead_pid()}.x3.part"
    for p in (dead, live, other):
        p.write_bytes(b"partial")
    assert remove_stale_parts(out) == [dead]
    with atomic_output(out) as tmp:
        assert tmp.name.startswith(f".a.mcap.{os.getpid()}.") and tmp.suffix == ".part"
        tmp.write_bytes(b"new")
    assert out.read_bytes() == b"new"
    assert live.exists() and other.exists() and not dead.exists()
