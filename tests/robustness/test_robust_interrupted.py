"""Interrupted runs (issue 8): SIGKILL a real ``python -m pipeline ingest|process`` while it
writes; the destination is then absent or complete and valid, never partial.

How outputs are written (pipeline/core/fileio.py ``atomic_output``): into a temporary file made by
``tempfile.mkstemp`` in the destination's directory, named ``.<name>.<pid>@<host>.<random>.part``
(hidden, and ending in ``.part``, never ``.mcap``), fsync'ed and renamed onto the destination
with ``os.replace`` only when complete. SIGKILL skips the cleanup, so such a ``.part`` file may
be left behind; these tests check every leftover has that name, and that a later run is not
disturbed by it and removes it (its writer's process is gone).

The input is the 4250 s "paper" preset (425,000 frames, 22 MB), big enough that the write
takes a while; each kill waits for the temporary file to appear (the write has begun), then a
short delay, so the kills land mid-write rather than during start-up.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from pipeline.archive.reader import ArchiveReader
from pipeline.core.fileio import sha256_file
from pipeline.core.session import Session
from pipeline.ingest.stage import ingest
from pipeline.sim.config import PRESETS, SimConfig
from pipeline.sim.encode import write_bin
from pipeline.sim.record import simulate_record

REPO = Path(__file__).resolve().parents[2]
N_PAPER = 425_000
SESSION = Session(latitude_deg=55.75, heading_ref_deg=0.0, height_m=156.0)
SESSION_ARGS = ["--latitude-deg", "55.75", "--heading-deg", "0", "--height-m", "156"]


@pytest.fixture(scope="module")
def paper(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("paper")
    rec, _ = simulate_record(PRESETS["paper"])
    write_bin(rec, d / "paper.bin")
    ingest(d / "paper.bin", d / "paper.mcap", session=SESSION)
    return {"bin": d / "paper.bin", "mcap": d / "paper.mcap"}


def _start(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pipeline", *args, "-q"], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _kill_mid_write(proc: subprocess.Popen, out: Path, delay_s: float,
                    timeout_s: float = 60.0) -> bool:
    """Wait until the temporary file of ``out`` appears, sleep ``delay_s``, SIGKILL ``proc``.

    Returns True if the kill happened (False: the run finished before the temporary file was
    seen, which the caller treats as a failure of the test's timing, not of the product).
    """
    pattern = f".{out.name}.*.part"
    t_end = time.monotonic() + timeout_s
    while not list(out.parent.glob(pattern)):
        if proc.poll() is not None:
            return False
        if time.monotonic() > t_end:
            proc.kill()
            proc.wait()
            raise AssertionError(f"no {pattern} appeared within {timeout_s} s")
        time.sleep(0.002)
    time.sleep(delay_s)
    proc.kill()  # SIGKILL, to this one child only
    proc.wait()
    return True


def _check_destination(out: Path, n_messages: int | None) -> str:
    """'absent' or 'complete' (asserting validity); leftovers must be named *.part."""
    others = [p.name for p in out.parent.iterdir() if p.name != out.name]
    leftovers = [n for n in others if n.startswith(f".{out.name}.")]
    for name in leftovers:
        assert re.fullmatch(rf"\.{re.escape(out.name)}\.[^/]+\.part", name), name
        assert not name.endswith(".mcap")
    if not out.exists():
        return "absent"
    with open(out, "rb") as fh:  # the mcap library reads it and finds its summary
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics is not None
    if n_messages is not None:
        assert len(ArchiveReader(out).read_imu()["log_time_ns"]) == n_messages
    return "complete"


def test_ingest_killed_mid_write_leaves_no_partial_archive(paper: dict[str, Path],
                                                           tmp_path: Path) -> None:
    outcomes = []
    for k, delay in enumerate((0.0, 0.1, 0.3)):
        d = tmp_path / f"k{k}"
        d.mkdir()
        out = d / "out.mcap"
        proc = _start(["ingest", str(paper["bin"]), "-o", str(out), *SESSION_ARGS])
        assert _kill_mid_write(proc, out, delay), "ingest finished before it was killed"
        outcomes.append((_check_destination(out, N_PAPER), bool(list(d.glob("*.part")))))
    # at least one kill landed while the temporary file was being written
    assert ("absent", True) in outcomes, outcomes
    # a later run is not disturbed by a leftover temporary file and completes the archive
    d = tmp_path / "k0"
    run = subprocess.run([sys.executable, "-m", "pipeline", "ingest", str(paper["bin"]), "-o",
                          str(d / "out.mcap"), "-q", *SESSION_ARGS], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert _check_destination(d / "out.mcap", N_PAPER) == "complete"
    # ... and clears the temporary file the killed writer left (its process is gone)
    assert not list(d.glob("*.part"))


def test_process_killed_mid_write_leaves_no_partial_archive(paper: dict[str, Path],
                                                            tmp_path: Path) -> None:
    outcomes = []
    for k, delay in enumerate((0.0, 0.2)):
        d = tmp_path / f"k{k}"
        d.mkdir()
        out = d / "p.mcap"
        proc = _start(["process", str(paper["mcap"]), "-o", str(out)])
        assert _kill_mid_write(proc, out, delay), "process finished before it was killed"
        outcomes.append(_check_destination(out, N_PAPER))
    assert "absent" in outcomes, outcomes


def test_existing_output_replaced_only_with_overwrite(paper: dict[str, Path],
                                                      tmp_path: Path) -> None:
    out = tmp_path / "out.mcap"
    small = tmp_path / "small.bin"
    rec, _ = simulate_record(SimConfig(duration_s=20.0))
    write_bin(rec, small)
    ingest(small, out, session=SESSION)
    before = sha256_file(out)

    # without --overwrite: refused, one line, the old archive untouched
    run = subprocess.run([sys.executable, "-m", "pipeline", "ingest", str(paper["bin"]), "-o",
                          str(out), "-q"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert run.returncode != 0
    assert run.stderr.strip().splitlines() == [
        f"pipeline: error: {out}: exists; pass --overwrite to replace it"]
    assert sha256_file(out) == before

    # with --overwrite but killed mid-write: still the old, complete archive
    proc = _start(["ingest", str(paper["bin"]), "-o", str(out), "--overwrite", *SESSION_ARGS])
    assert _kill_mid_write(proc, out, 0.0)
    assert sha256_file(out) == before
    assert _check_destination(out, len(rec)) == "complete"

    # with --overwrite to the end: replaced by the new complete archive
    run = subprocess.run([sys.executable, "-m", "pipeline", "ingest", str(paper["bin"]), "-o",
                          str(out), "--overwrite", "-q", *SESSION_ARGS], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert sha256_file(out) != before
    assert _check_destination(out, N_PAPER) == "complete"
