"""The mistakes users make, run through the real CLI in subprocesses (``python -m pipeline``).

Each case asserts the exit code (2: a bad input, option or file; 1: a failed calibration or
batch row), exactly one line on stderr that starts ``pipeline: error:`` and names the path or
the option as typed, no traceback, nothing on stdout, and a file system left as it was (the
inputs and the output directory are snapshot before and after). One short simulated record
(20 s) serves every case; each case is one subprocess of about half a second.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import polars as pl
import pytest
import typer
from support.cli_subprocess import unprivileged_prefix

from pipeline.cli.app import app
from pipeline.core.vocabulary import METHODS, PASSPORT_AUTO, PassportMethod
from pipeline.ingest.stage import ingest
from pipeline.process.stage import ProcessOptions, process
from pipeline.sim.config import SimConfig
from pipeline.sim.stage import simulate_to_file

PIPELINE = [sys.executable, "-m", "pipeline"]
RERUN = Path(sys.executable).with_name("rerun")
# A 20 s record processes with 5 s of levelling and 10 s of control: enough for the cases
# that need a processed archive, and quick.
SHORT = ["--align-s", "5", "--control-s", "10"]


def cli(*args: str, cwd: Path | None = None, env: dict[str, str] | None = None,
        prefix: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    return subprocess.run([*prefix, *PIPELINE, *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=120)


def snapshot(root: Path) -> dict[str, tuple[bool, int, int, int]]:
    """Every file and directory below ``root``: (is a dir, size, mtime in ns, mode)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            st = path.lstat()
            out[str(path.relative_to(root))] = (path.is_dir(), 0 if path.is_dir() else
                                                st.st_size, st.st_mtime_ns, st.st_mode)
    return out


@pytest.fixture(scope="session")
def inputs(tmp_path_factory) -> Path:
    """The inputs every case reads (never writes): a dump with its session beside it, its raw
    and processed archives, a dump without a session, and wrong kinds of files."""
    d = tmp_path_factory.mktemp("inputs")
    cfg = SimConfig(duration_s=20.0, seed=5)
    simulate_to_file(cfg, d / "u.bin")
    ingest(d / "u.bin", d / "u.mcap")
    process(d / "u.mcap", d / "u.processed.mcap", ProcessOptions(align_s=5.0, control_s=10.0))
    simulate_to_file(cfg, d / "nosession.bin")
    (d / "nosession.bin.session.toml").unlink()
    simulate_to_file(SimConfig(duration_s=1.0), d / "t.csv")
    text = (d / "t.csv").read_text().splitlines()
    header = [ln for ln in text if ln.startswith("#")] + [text[len(
        [ln for ln in text if ln.startswith("#")])]]
    (d / "header-only.csv").write_text("\n".join(header) + "\n")
    (d / "first-frame.bin").write_bytes((d / "u.bin").read_bytes()[:30])
    (d / "empty.bin").write_bytes(b"")
    (d / "notes.txt").write_text("calibration notes, not a dump\n")
    (d / "dir").mkdir()
    (d / "dir" / "readme.md").write_text("not an input of batch\n")
    (d / "bad.toml").write_text("latitude_deg = [\n")
    (d / "nan.toml").write_text("latitude_deg = nan\nheading_ref_deg = 0.0\n")
    (d / "passport.bad.toml").write_text("[gyro\n")
    return d


#: The cases, one [[case]] table each (name, argv, expect and, where it is not 2, code).
MISTAKES = Path(__file__).with_name("mistakes.toml")


@dataclass(frozen=True)
class Case:
    name: str
    argv: tuple[str, ...]  # {i}: the inputs directory, {o}: this case's output directory
    expect: tuple[str, ...]  # every one of these in the stderr line
    code: int = 2


def load_cases(path: Path) -> list[Case]:
    """The [[case]] tables of ``path`` in file order; "{short}" in an argv becomes SHORT."""
    with path.open("rb") as fh:
        tables = tomllib.load(fh)["case"]
    cases = []
    for table in tables:
        argv = [a for arg in table.pop("argv") for a in (SHORT if arg == "{short}" else [arg])]
        cases.append(Case(argv=tuple(argv), expect=tuple(table.pop("expect")), **table))
    return cases


CASES = load_cases(MISTAKES)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_mistake_gives_one_line_and_leaves_nothing(case: Case, inputs: Path,
                                                   tmp_path: Path) -> None:
    argv = [a.format(i=inputs, o=tmp_path) for a in case.argv]
    before = (snapshot(inputs), snapshot(tmp_path))
    proc = cli(*argv, cwd=tmp_path)
    lines = proc.stderr.splitlines()
    assert "Traceback" not in proc.stderr, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("pipeline: error: "), proc.stderr
    for part in case.expect:
        assert part in lines[0], lines[0]
    assert proc.returncode == case.code, proc.stderr
    assert proc.stdout == ""
    assert (snapshot(inputs), snapshot(tmp_path)) == before, "the file system changed"


def test_read_only_output_directory(inputs: Path) -> None:
    """Output into a directory the user may not write: one line with the path and the OS's
    reason, for ingest, simulate and run. As root every directory is writable, so the CLI
    then runs as user nobody (setpriv), in a directory nobody can enter."""
    prefix = unprivileged_prefix()
    base = Path(tempfile.mkdtemp(prefix="pipeline-ro-"))
    # numba caches compiled kernels beside the package; user nobody writes them elsewhere.
    cache = Path(tempfile.mkdtemp(prefix="pipeline-ro-numba-"))
    cache.chmod(0o777)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    if prefix:
        # user nobody must be able to reach the checkout's package (a clone inside a 0700
        # folder, such as mktemp -d or /root, is not); .ci/run makes its clone reachable.
        probe = subprocess.run([*prefix, sys.executable, "-c", "import pipeline"], cwd=base,
                               env=env, capture_output=True, text=True)
        if probe.returncode != 0:
            shutil.rmtree(base, ignore_errors=True)
            shutil.rmtree(cache, ignore_errors=True)
            pytest.skip("user nobody cannot read this checkout, so nothing can be made "
                        f"read-only for the CLI as root: {probe.stderr.strip()[-200:]}")
    try:
        base.chmod(0o755)
        shutil.copy(inputs / "u.bin", base / "u.bin")
        shutil.copy(inputs / "u.bin.session.toml", base / "u.bin.session.toml")
        for p in base.iterdir():
            p.chmod(0o644)
        ro = base / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        before = snapshot(base)
        for argv, path in (
            (("ingest", str(base / "u.bin"), "-o", str(ro / "a.mcap")), ro / "a.mcap"),
            (("simulate", str(ro / "s.bin"), "--duration-s", "1"), ro / "s.bin"),
            (("run", str(base / "u.bin"), "-o", str(ro / "out")), ro / "out"),
            (("run", str(base / "u.bin"), "-o", str(ro)), ro / "u.mcap"),
        ):
            proc = cli(*argv, cwd=base, prefix=prefix, env=env)
            lines = proc.stderr.splitlines()
            assert proc.returncode == 2 and len(lines) == 1, proc.stderr
            assert str(path) in lines[0] and "permission denied" in lines[0].lower(), lines[0]
            assert snapshot(base) == before
    finally:
        ro.chmod(0o755)
        shutil.rmtree(base)
        shutil.rmtree(cache)


def test_batch_exits_1_when_a_row_failed_and_skips_duplicates(inputs: Path,
                                                              tmp_path: Path) -> None:
    fleet = tmp_path / "dumps"
    fleet.mkdir()
    for name in ("a.bin", "b.bin"):  # the same record twice
        shutil.copy(inputs / "u.bin", fleet / name)
        shutil.copy(inputs / "u.bin.session.toml", fleet / f"{name}.session.toml")
    shutil.copy(inputs / "notes.txt", fleet / "c.txt")
    out = tmp_path / "out"
    proc = cli("batch", str(fleet), "-o", str(out), "--jobs", "1", *SHORT, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.splitlines()[-1] == (
        "pipeline: error: 1 of 2 input(s) of this batch failed; see the error rows of "
        f"{out / 'fleet.parquet'}")
    assert f"skipped {fleet / 'b.bin'}: same content (sha256) as {fleet / 'a.bin'}" \
        in proc.stdout
    rows = {Path(r["input"]).name: r for r in pl.read_parquet(out / "fleet.parquet").iter_rows(
        named=True)}
    assert {n: rows[n]["status"] for n in rows} == {"a.bin": "ok", "c.txt": "error"}
    # The failed row left no outputs of its own.
    assert not list(out.glob("c.*"))


def test_spawn_without_a_display_fails_fast_and_keeps_the_rrd(inputs: Path,
                                                            tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    rrd = tmp_path / "v.rrd"
    proc = cli("view", str(inputs / "u.processed.mcap"), "--save", str(rrd), "--spawn",
               env=env, cwd=tmp_path)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "--spawn: no display" in lines[0] and str(rrd) in lines[0]
    verify = subprocess.run([str(RERUN), "rrd", "verify", str(rrd)], capture_output=True,
                            text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr


def test_spawn_finds_the_shipped_viewer_without_the_venv_on_path(inputs: Path,
                                                                 tmp_path: Path) -> None:
    """No `rerun` on PATH and a display that does not exist: the viewer of the rerun-sdk is
    started (it is the one that reports the X server), the error comes within seconds."""
    env = dict(os.environ, PATH="/usr/bin:/bin", DISPLAY=":97")
    env.pop("WAYLAND_DISPLAY", None)
    start = time.monotonic()
    proc = cli("view", str(inputs / "u.processed.mcap"), "--save", str(tmp_path / "v.rrd"),
               "--spawn", env=env, cwd=tmp_path)
    elapsed = time.monotonic() - start
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "the viewer exited with code" in lines[0] and "X server" in lines[0], lines[0]
    # Loading the archive and writing the .rrd take a few seconds on a loaded machine; the
    # viewer's own failure is seen within the 3 s watch.
    assert elapsed < 60 and (tmp_path / "v.rrd").is_file()


def test_every_command_has_quiet_and_json() -> None:
    group = typer.main.get_command(app)
    for name, command in group.commands.items():  # type: ignore[attr-defined]
        opts = {o for p in command.params for o in p.opts}
        assert {"--quiet", "-q", "--json"} <= opts, name


def test_passport_method_choices_are_the_vocabulary() -> None:
    assert [m.value for m in PassportMethod] == [PASSPORT_AUTO, *METHODS]


def test_help_lists_the_choices_and_the_exit_codes() -> None:
    proc = cli("process", "--help", env=dict(os.environ, COLUMNS="200"))
    assert proc.returncode == 0
    assert "fill|span|refuse" in proc.stdout
    assert "auto|controlled|traditional|direct" in proc.stdout
    top = cli("--help", env=dict(os.environ, COLUMNS="200"))
    assert "Exit codes: 0 done; 1 the calibration could not be made" in top.stdout


def test_quiet_and_json_of_simulate(tmp_path: Path) -> None:
    proc = cli("simulate", str(tmp_path / "q.bin"), "--duration-s", "1", "-q")
    assert proc.returncode == 0 and proc.stdout == "" and proc.stderr == ""
    proc = cli("simulate", str(tmp_path / "j.bin"), "--duration-s", "1", "--json")
    out = json.loads(proc.stdout)
    assert out["session"] == str(tmp_path / "j.bin.session.toml") and out["n_samples"] == 100
