"""Stopped, killed and misnamed, through the real CLI in subprocesses (issue 32).

SIGTERM and SIGHUP are sent to a real ``python -m pipeline`` while its outputs are half written:
the run's raw archive is complete and the processed archive's temporary file exists (the test
waits for that file, so the signal always lands mid-write). The run must then leave nothing
(the raw archive and the directory it made go too), exit 128 + the signal number and say so in
one line; a stopped batch stops its workers and leaves the fleet table as it was. A SIGKILLed
run leaves its temporary file; the next command writing into that directory removes it with one
note, and leaves a live process's file alone. A session file under a name that is not read is
named in one note; a number out of range is named with its value.

The input is the committed sample ``static-900s-faults.bin`` (900 s at 100 Hz): its run takes
a few seconds, of which the processed archive is written for more than one.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipeline.core.stale import HOST_TAG
from pipeline.fleet.table import error_row, rows_to_frame, write_fleet
from pipeline.sim.config import SimConfig
from pipeline.sim.stage import simulate_to_file

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "sample_logs" / "static-900s-faults.bin"
SESSION = REPO / "sample_logs" / "test-stand.session.toml"
PIPELINE = [sys.executable, "-m", "pipeline"]
SHORT = ["--align-s", "5", "--control-s", "10"]
WAIT_S = 120.0


def _start(*args: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([*PIPELINE, *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_for(proc: subprocess.Popen, directory: Path, pattern: str) -> None:
    """Block until a file matching ``pattern`` exists in ``directory`` (the write has begun);
    fail if the command ends first or nothing appears within :data:`WAIT_S`."""
    t_end = time.monotonic() + WAIT_S
    while not (directory.is_dir() and list(directory.glob(pattern))):
        if proc.poll() is not None:
            raise AssertionError(f"ended before {pattern} appeared: {proc.communicate()}")
        if time.monotonic() > t_end:
            proc.kill()
            proc.communicate()
            raise AssertionError(f"no {pattern} within {WAIT_S} s")
        time.sleep(0.005)


def _children(pid: int) -> list[int]:
    """The child processes of ``pid`` (Linux /proc), its batch workers."""
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")  # a zombie has ended (its new parent reaps it)


@pytest.mark.parametrize("signame, code", [("SIGTERM", 143), ("SIGHUP", 129)])
def test_run_stopped_mid_write_leaves_nothing(signame: str, code: int, tmp_path: Path) -> None:
    out = tmp_path / "st"
    proc = _start("run", str(SAMPLE), "-o", str(out), "--session", str(SESSION), cwd=tmp_path)
    _wait_for(proc, out, ".static-900s-faults.processed.mcap.*.part")
    assert (out / "static-900s-faults.mcap").is_file()  # the raw archive is complete
    proc.send_signal(getattr(signal, signame))
    stdout, stderr = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == code, stderr
    assert stderr.splitlines() == [f"pipeline: stopped by {signame}"], stderr
    assert not out.exists(), sorted(p.name for p in out.iterdir())


def test_batch_stopped_stops_its_workers_and_keeps_the_fleet_table(tmp_path: Path) -> None:
    """A batch of two units, one of them with its session file misnamed (named in a note),
    stopped while the other's processed archive is half written."""
    dumps, out = tmp_path / "dumps", tmp_path / "out"
    dumps.mkdir()
    out.mkdir()
    # The fleet table of an earlier batch (one error row), which the stopped one must keep.
    write_fleet(rows_to_frame([error_row(tmp_path / "old.bin", "0" * 64, "an earlier row")]),
                out / "fleet.parquet", csv=out / "fleet.csv")
    table = {p.name: p.read_bytes() for p in out.iterdir()}
    shutil.copy(SAMPLE, dumps / "a.bin")
    shutil.copy(SESSION, dumps / "a.bin.session.toml")
    simulate_to_file(SimConfig(duration_s=20.0, seed=4), dumps / "m.bin")
    (dumps / "m.bin.session.toml").rename(dumps / "m.session.toml")
    proc = _start("batch", str(dumps), "-o", str(out), "-j", "2", *SHORT, cwd=tmp_path)
    _wait_for(proc, out, ".a.processed.mcap.*.part")
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 143, stderr
    lines = stderr.splitlines()
    assert lines[-1] == "pipeline: stopped by SIGTERM", stderr
    assert f"pipeline: note: {dumps / 'm.session.toml'} is not read as the session of m.bin: " \
        "a dump's session file is named m.bin.session.toml (rename it, or pass --session " \
        f"{dumps / 'm.session.toml'})" in lines, stderr
    assert "Traceback" not in stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == table  # nothing else is left
    t_end = time.monotonic() + 30.0
    while not all(_gone(pid) for pid in workers) and time.monotonic() < t_end:
        time.sleep(0.05)
    assert workers and all(_gone(pid) for pid in workers)


def test_killed_run_leaves_a_temporary_file_the_next_command_removes(tmp_path: Path) -> None:
    out = tmp_path / "st"
    proc = _start("run", str(SAMPLE), "-o", str(out), "--session", str(SESSION), cwd=tmp_path)
    _wait_for(proc, out, ".static-900s-faults.mcap.*.part")
    proc.kill()
    proc.communicate()
    [stale] = out.glob(".*.part")
    assert stale.name.split(".")[-3] == f"{proc.pid}@{HOST_TAG}"
    # A live writer's file and another machine's stay.
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        live = out / f".x.mcap.{sleeper.pid}@{HOST_TAG}.abc.part"
        other = out / f".y.mcap.{proc.pid}@another-host.abc.part"
        live.write_bytes(b"partial")
        other.write_bytes(b"partial")
        done = subprocess.run([*PIPELINE, "simulate", str(out / "s.bin"), "--duration-s", "1",
                               "-q"], cwd=tmp_path, capture_output=True, text=True,
                              timeout=WAIT_S)
    finally:
        sleeper.kill()
        sleeper.wait()
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines() == [
        f"pipeline: note: removed 1 temporary file(s) of killed runs in {out}: {stale.name}"]
    assert not stale.exists() and live.exists() and other.exists()


@pytest.mark.parametrize("misnamed", ["u1.session.toml", "u1.toml"])
def test_misnamed_session_file_is_named_in_one_note(misnamed: str, tmp_path: Path) -> None:
    simulate_to_file(SimConfig(duration_s=20.0, seed=4), tmp_path / "u1.bin")
    (tmp_path / "u1.bin.session.toml").rename(tmp_path / misnamed)
    proc = subprocess.run([*PIPELINE, "ingest", "u1.bin", "-o", "u1.mcap", "-q"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=WAIT_S)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.splitlines() == [
        f"pipeline: note: {misnamed} is not read as the session of u1.bin: a dump's session "
        f"file is named u1.bin.session.toml (rename it, or pass --session {misnamed})"]


@pytest.mark.parametrize("argv, line", [
    (("batch", "d", "-o", "o", "--jobs", "0"), "--jobs 0: Input should be greater than or "
                                               "equal to 1 (see 'pipeline batch --help')"),
    (("batch", "d", "-o", "o", "-j0"), "-j 0: Input should be greater than or equal to 1"),
    (("view", "a.mcap", "--web-port=70000"), "--web-port 70000: Input should be less than or "
                                             "equal to 65535"),
])
def test_range_error_repeats_the_value(argv: tuple[str, ...], line: str, tmp_path: Path) -> None:
    proc = subprocess.run([*PIPELINE, *argv], cwd=tmp_path, capture_output=True, text=True,
                          timeout=WAIT_S)
    assert proc.returncode == 2
    [only] = proc.stderr.splitlines()
    assert only.startswith(f"pipeline: error: {line}"), only
    assert os.listdir(tmp_path) == []
