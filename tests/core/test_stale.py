"""Stale temporary files: those of dead processes of this host go, with one note; the rest stay."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from pipeline.core import notes
from pipeline.core.fileio import atomic_output
from pipeline.core.stale import HOST_TAG, owner, remove_stale


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_owner_reads_pid_and_host_from_the_name() -> None:
    assert owner(Path(f".a.b.mcap.123@{HOST_TAG}.k_9x.part")) == (123, HOST_TAG)
    assert owner(Path(".a.mcap.123.k_9x.part")) is None  # an older name: no host
    assert owner(Path("a.mcap")) is None


def test_only_dead_writers_of_this_host_are_removed_with_one_note(tmp_path: Path,
                                                                  monkeypatch) -> None:
    said: list[str] = []
    monkeypatch.setattr(notes, "_sinks", [said.append])
    dead = _dead_pid()
    stale = [tmp_path / f".a.mcap.{dead}@{HOST_TAG}.x1.part",
             tmp_path / f".b.rrd.{dead}@{HOST_TAG}.x2.part"]
    kept = [tmp_path / f".c.mcap.{os.getpid()}@{HOST_TAG}.x3.part",  # alive
            tmp_path / f".d.mcap.{dead}@other-host.x4.part",  # another machine
            tmp_path / f".e.mcap.{dead}.x5.part"]  # no host in the name
    for p in stale + kept:
        p.write_bytes(b"partial")
    with atomic_output(tmp_path / "new.toml") as tmp:
        tmp.write_text("x")
    assert all(p.exists() for p in kept) and not any(p.exists() for p in stale)
    assert len(said) == 1 and said[0].startswith(f"removed 2 temporary file(s) of killed runs "
                                                 f"in {tmp_path}: "), said
    assert remove_stale(tmp_path) == [] and len(said) == 1  # nothing more to remove, no note
