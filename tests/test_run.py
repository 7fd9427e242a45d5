"""`pipeline run` and `pipeline batch` end to end, in subprocesses, on simulated dumps."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from mcap.reader import make_reader
from support.cli_subprocess import pipeline_cli as _cli

from pipeline.sim.config import SimConfig
from pipeline.sim.faults import FaultSpec
from pipeline.sim.stage import simulate_to_file

RERUN = Path(sys.executable).with_name("rerun")
SESSION_TOML = """\
[session]
serial = "SN-{n}"
latitude_deg = 55.75
longitude_deg = 37.62
height_m = 156.0
heading_ref_deg = 0.0
"""


@pytest.fixture(scope="module")
def dumps(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("dumps")
    simulate_to_file(SimConfig(duration_s=400.0, seed=21, gyro_bias_dph=(0.6, 1.1, -0.9)),
                     tmp / "unit-a.bin", faults=FaultSpec(corrupt=1, duplicate=1, seed=2))
    simulate_to_file(SimConfig(duration_s=300.0, seed=22), tmp / "unit-b.csv")
    (tmp / "unit-c.bin").write_bytes(bytes(np.random.default_rng(0).integers(0, 256, 4000,
                                                                             dtype=np.uint8)))
    (tmp / "stand.session.toml").write_text(SESSION_TOML.format(n=1))
    return tmp


def test_run_writes_every_output_and_json(dumps, tmp_path) -> None:
    out = tmp_path / "out"
    proc = _cli("run", str(dumps / "unit-a.bin"), "-o", str(out), "--session",
                str(dumps / "stand.session.toml"), "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    paths = {k: Path(v) for k, v in result["paths"].items()}
    assert paths == {"archive": out / "unit-a.mcap", "processed": out / "unit-a.processed.mcap",
                     "rrd": out / "unit-a.rrd", "passport": out / "unit-a.passport.toml",
                     "report": out / "unit-a.report.html"}
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths.values())
    truth = json.loads((dumps / "unit-a.bin.truth.json").read_text())
    true_dph = np.array(truth["effective_gyro_bias_dph"])
    # Estimates within 4 sigma of the truth, in the JSON and in the processed archive alike.
    with open(paths["processed"], "rb") as fh:
        meta = {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}
    for method in ("controlled", "traditional", "direct"):
        est = result["estimates"][method]
        bias, sigma = np.array(est["bias_dph"]), np.array(est["sigma_dph"])
        assert np.all(np.abs(bias - true_dph) < 4 * sigma), (method, bias, sigma)
        rec = meta[f"gyro_bias.{method}"]
        np.testing.assert_array_equal([float(rec[f"{a}_dph"]) for a in "xyz"], bias)
    assert result["ingest"]["frames_corrupted"] == 1
    assert result["ingest"]["duplicates_dropped"] == 1
    assert result["session"]["serial"] == "SN-1"
    ratios = result["verification"]
    assert ratios["in_sample.traditional.speed_ratio"] > 1.0
    # The raw archive is readable by the mcap library and holds the dump's samples.
    with open(paths["archive"], "rb") as fh:
        summary = make_reader(fh).get_summary()
    counts = {summary.channels[c].topic: n
              for c, n in summary.statistics.channel_message_counts.items()}
    assert counts["/imu/data"] == 40000 - 1  # one frame lost to its CRC, the duplicate dropped
    # The .rrd verifies with Rerun's own checker.
    verify = subprocess.run([str(RERUN), "rrd", "verify", str(paths["rrd"])],
                            capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stdout + verify.stderr
    # The passport parses and holds the estimate it says it holds.
    passport = tomllib.loads(paths["passport"].read_text())
    method = result["passport_method"]
    np.testing.assert_allclose(passport["gyro"]["bias_dph"],
                               result["estimates"][method]["bias_dph"], rtol=0, atol=1e-12)


def test_run_refuses_existing_outputs_before_doing_anything(dumps, tmp_path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "unit-a.rrd").write_text("keep me")
    proc = _cli("run", str(dumps / "unit-a.bin"), "-o", str(out), "--session",
                str(dumps / "stand.session.toml"))
    assert proc.returncode != 0 and "--overwrite" in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["unit-a.rrd"]
    assert (out / "unit-a.rrd").read_text() == "keep me"


def test_run_prints_the_table_and_paths(dumps, tmp_path) -> None:
    proc = _cli("run", str(dumps / "unit-b.csv"), "-o", str(tmp_path), "--session",
                str(dumps / "stand.session.toml"))
    assert proc.returncode == 0, proc.stderr
    for word in ("controlled", "traditional", "direct", "± ", "passport", "unit-b.rrd"):
        assert word in proc.stdout


def test_batch_gives_good_rows_and_an_error_row(dumps, tmp_path) -> None:
    out = tmp_path / "fleet"
    proc = _cli("batch", str(dumps), "-o", str(out), "--session",
                str(dumps / "stand.session.toml"), "--jobs", "2")
    assert proc.returncode == 1, proc.stderr  # a row failed: the exit code says so
    assert proc.stderr.splitlines()[-1].startswith("pipeline: error: 1 of 3 input(s)")
    table = pl.read_parquet(out / "fleet.parquet")
    assert pl.read_csv(out / "fleet.csv", schema=table.schema).equals(table)
    rows = {Path(r["input"]).name: r for r in table.iter_rows(named=True)}
    assert set(rows) == {"unit-a.bin", "unit-b.csv", "unit-c.bin"}
    assert rows["unit-c.bin"]["status"] == "error"
    assert "not a dump" in rows["unit-c.bin"]["error"]
    for name in ("unit-a.bin", "unit-b.csv"):
        row = rows[name]
        # The simulator wrote each dump's own session file beside it: it wins over --session.
        assert row["status"] == "ok" and row["error"] is None and row["serial"] == "SIM-0001"
        truth = json.loads((dumps / f"{name}.truth.json").read_text())
        for i, axis in enumerate("xyz"):
            est, sig = row[f"direct_{axis}_dph"], row[f"direct_sigma_{axis}_dph"]
            assert abs(est - truth["effective_gyro_bias_dph"][i]) < 4 * sig
    assert rows["unit-a.bin"]["frames_corrupted"] == 1
    assert (out / "unit-a.processed.mcap").is_file() and (out / "unit-b.rrd").is_file()


def test_batch_refuses_before_any_work_when_a_certificate_is_left(dumps, tmp_path) -> None:
    # Every output of a unit is checked before any work, the certificate too: one left by an
    # earlier run is not overwritten silently (exit 2, one line naming it, the file unchanged,
    # nothing else written).
    out = tmp_path / "fleet"
    out.mkdir()
    left = out / "unit-b.report.html"
    left.write_text("<html>an earlier certificate</html>")
    proc = _cli("batch", str(dumps / "unit-b.csv"), "-o", str(out), "--session",
                str(dumps / "stand.session.toml"))
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert line.startswith("pipeline: error: ") and str(left) in line and "--overwrite" in line
    assert left.read_text() == "<html>an earlier certificate</html>"
    assert sorted(p.name for p in out.iterdir()) == ["unit-b.report.html"]
