"""`pipeline batch --fleet`: the table accumulates, known records are skipped, each unit's own
session file wins, the Parquet file carries timestamps, units and version, and a killed batch
leaves the old table intact. Real CLI in subprocesses, real simulated dumps."""

from __future__ import annotations

import datetime as dt
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
import pytest
from support.cli_subprocess import pipeline_cli as _cli

from pipeline import __version__
from pipeline.core.fileio import sha256_file
from pipeline.sim.config import SimConfig
from pipeline.sim.stage import simulate_to_file

SHARED = """\
[session]
unit = "SIM-FOG"
serial = "SHARED-SERIAL"
site = "test stand 1"
latitude_deg = 55.75
longitude_deg = 37.62
height_m = 156.0
heading_ref_deg = 0.0
start_utc = "2026-01-01T00:00:00Z"
"""
# 200 s: 60 s levelling + 60 s control and enough free flight for the traditional fit; each
# unit runs in a few seconds.
DURATION_S = 200.0


@pytest.fixture(scope="module")
def dumps(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("units")
    for i, bias in enumerate([(0.5, -0.4, 0.9), (1.0, -0.8, 1.2), (-0.3, 0.2, 0.6)]):
        simulate_to_file(SimConfig(duration_s=DURATION_S, seed=40 + i, gyro_bias_dph=bias),
                         tmp / f"u{i}.bin")
    # u0 and u1 have their own session files (serial, start time); u2 takes the shared one's.
    (tmp / "u2.bin.session.toml").unlink()  # the one the simulator wrote
    (tmp / "u0.bin.session.toml").write_text(
        '[session]\nserial = "SN-100"\nstart_utc = "2026-03-02T10:30:00+03:00"\n')
    (tmp / "u1.bin.session.toml").write_text(
        'serial = "SN-101"\nstart_utc = "2026-03-03T08:00:00Z"\n')
    (tmp / "stand.toml").write_text(SHARED)
    return tmp


def _batch(dumps: Path, spec: str, out: Path, fleet: Path, *extra: str):
    return _cli("batch", spec, "-o", str(out), "--fleet", str(fleet), "--session",
                str(dumps / "stand.toml"), "--jobs", "2", *extra)


@pytest.fixture(scope="module")
def runs(dumps, tmp_path_factory) -> dict:
    """Three batches into one fleet table: u0 and u1; then the whole directory; then u0 again
    with --overwrite. The table after each, and each batch's output."""
    tmp = tmp_path_factory.mktemp("plant")
    out, fleet = tmp / "out", tmp / "plant" / "fleet.parquet"
    done: dict = {"fleet": fleet}
    for name, spec, extra in (("first", str(dumps / "u[01].bin"), ()),
                              ("second", str(dumps), ("--json",)),
                              ("third", str(dumps / "u0.bin"), ("--overwrite",))):
        proc = _batch(dumps, spec, out, fleet, *extra)
        assert proc.returncode == 0, proc.stderr
        done[name] = proc
        done[f"{name}_table"] = pl.read_parquet(fleet)
        done[f"{name}_meta"] = pl.read_parquet_metadata(fleet)
    return done


def test_fleet_accumulates_skips_known_records_and_overwrites(runs, dumps) -> None:
    t1, t2, t3 = runs["first_table"], runs["second_table"], runs["third_table"]
    assert t1.height == 2 and set(t1["serial"]) == {"SN-100", "SN-101"}
    assert t2.height == 3
    second = json.loads(runs["second"].stdout)
    assert len(second["rows"]) == 1 and second["fleet_rows"] == 3
    assert [s["reason"].startswith("already in") for s in second["skipped"]] == [True, True]
    assert [r["input"].rsplit("/", 1)[1] for r in second["rows"]] == ["u2.bin"]
    # The rows of the first batch are kept as they were (same values, not recomputed).
    kept = t2.filter(pl.col("serial").is_in(["SN-100", "SN-101"])).sort("serial")
    assert kept.equals(t1.sort("serial"))
    assert sorted(t2["sha256"]) == sorted(sha256_file(dumps / f"u{i}.bin") for i in range(3))
    assert t3.height == 3 and t3["sha256"].n_unique() == 3
    assert "replaced 1 earlier row" in runs["third"].stdout
    assert "[1/1]" in runs["third"].stderr  # progress as units finish
    # Same dump, same software: processing again gives the same numbers.
    cols = [c for c in t1.columns if c.endswith("_dph")]
    again = t3.filter(pl.col("serial") == "SN-100").select(cols)
    assert again.equals(t1.filter(pl.col("serial") == "SN-100").select(cols))


def test_rows_carry_session_timestamp_estimates_and_metadata(runs, dumps) -> None:
    table, fleet = runs["third_table"], runs["fleet"]
    assert table.schema["start_utc"] == pl.Datetime("us", "UTC")
    rows = {r["input"].rsplit("/", 1)[1]: r for r in table.iter_rows(named=True)}
    # The unit's own file wins over --session for what it sets; the rest comes from --session.
    assert rows["u0.bin"]["serial"] == "SN-100"
    assert rows["u0.bin"]["start_utc"] == dt.datetime(2026, 3, 2, 7, 30, tzinfo=dt.UTC)
    assert rows["u1.bin"]["start_utc"] == dt.datetime(2026, 3, 3, 8, 0, tzinfo=dt.UTC)
    assert rows["u2.bin"]["serial"] == "SHARED-SERIAL"
    assert rows["u2.bin"]["start_utc"] == dt.datetime(2026, 1, 1, tzinfo=dt.UTC)
    for name, row in rows.items():
        assert row["status"] == "ok" and row["site"] == "test stand 1", row
        assert row["unit"] == "SIM-FOG" and row["software_version"] == __version__
        assert row["duration_s"] == pytest.approx(DURATION_S, abs=0.02)
        # The simulator's temperature warms from 30 towards 35 deg C with tau 600 s: over the
        # first 200 s its mean is 30 + 5 (1 - 600/200 (1 - e^(-1/3))) = 30.75 deg C.
        assert row["temperature_mean_c"] == pytest.approx(30.75, abs=0.05)
        assert row["faults"] == 0
        truth = json.loads((dumps / f"{name}.truth.json").read_text())
        for i, axis in enumerate("xyz"):
            for m in ("controlled", "traditional", "direct"):
                est, sig = row[f"{m}_{axis}_dph"], row[f"{m}_sigma_{axis}_dph"]
                # 4 sigma: a chance failure rate of 6e-5 per estimate over 27 of them.
                assert abs(est - truth["effective_gyro_bias_dph"][i]) < 4 * sig, (name, m)
    meta = runs["third_meta"]
    units = json.loads(meta["units"])
    assert units["direct_sigma_x_dph"] == "deg/h" and units["temperature_mean_c"] == "deg C"
    assert units["start_utc"] == "UTC" and units["frames_corrupted"] == "count"
    assert meta["software_version"] == __version__
    csv = pl.read_csv(fleet.with_suffix(".csv"), schema=table.schema)
    assert csv.equals(table)


def test_failed_row_gives_exit_code_1_and_is_retried_next_time(dumps, tmp_path) -> None:
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "garbage.bin").write_bytes(os.urandom(3000))
    fleet = tmp_path / "fleet.parquet"
    proc = _cli("batch", str(bad), "-o", str(tmp_path / "out"), "--fleet", str(fleet))
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines()[-1].startswith("pipeline: error: 1 of 1 input")
    assert pl.read_parquet(fleet)["status"].to_list() == ["error"]
    again = _cli("batch", str(bad), "-o", str(tmp_path / "out"), "--fleet", str(fleet))
    assert again.returncode == 1 and "already in" not in again.stdout
    assert pl.read_parquet(fleet).height == 1  # the error row replaced, not added


SHM = Path("/dev/shm")


def _named_semaphores() -> set[str]:
    """Names of the POSIX semaphores multiprocessing made (Linux keeps them in /dev/shm)."""
    return {p.name for p in SHM.glob("sem.mp-*")} if SHM.is_dir() else set()


def test_sigkill_during_a_batch_leaves_the_old_table_intact(dumps, tmp_path) -> None:
    out, fleet = tmp_path / "out", tmp_path / "fleet.parquet"
    first = _batch(dumps, str(dumps / "u0.bin"), out, fleet)
    assert first.returncode == 0, first.stderr
    before = fleet.read_bytes()
    proc = subprocess.Popen(
        [sys.executable, "-m", "pipeline", "batch", str(dumps), "-o", str(out), "--fleet",
         str(fleet), "--session", str(dumps / "stand.toml"), "--jobs", "1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    semaphores = _named_semaphores()
    deadline = time.monotonic() + 300
    line = b""
    while b"[1/2]" not in line and time.monotonic() < deadline:  # one unit done, one running
        line = proc.stderr.readline()
        assert line or proc.poll() is None, "batch ended before it was killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    # The kill takes multiprocessing's resource tracker with it, so the pool's named
    # semaphores stay in /dev/shm: remove the ones that appeared while the batch ran.
    for name in _named_semaphores() - semaphores:
        (SHM / name).unlink(missing_ok=True)
    assert proc.returncode == -signal.SIGKILL
    assert fleet.read_bytes() == before
    assert pl.read_parquet(fleet).height == 1
