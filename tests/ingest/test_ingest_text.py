"""Vendor text export, PSINS file and form detection (SOURCE.md: sample_logs/psins-lasergyro/)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from support.sample_data import PSINS_IMU as PSINS

from pipeline.core.errors import DumpFormatError
from pipeline.ingest.detect import detect_form
from pipeline.ingest.psins import decode_psins
from pipeline.ingest.text import decode_text
from pipeline.sim.config import SimConfig
from pipeline.sim.encode import csv_metadata, encode_bin, encode_csv
from pipeline.sim.record import simulate_record

CFG = SimConfig(duration_s=20.0, latitude_deg=48.5, heading_deg=33.0, seed=4)


@pytest.fixture(scope="module")
def record():
    rec, _ = simulate_record(CFG)
    rec.extra["note_x"] = np.arange(len(rec), dtype=float) * 0.5
    return rec


@pytest.mark.parametrize(("sep", "decimal"), [(";", ","), (",", "."), (";", ".")])
def test_text_export_gives_the_same_samples(record, sep: str, decimal: str) -> None:
    text = encode_csv(record, csv_metadata(CFG), sep=sep, decimal=decimal)
    rec, diag, session = decode_text(text.encode(), name="x.csv")
    assert diag.faults == []
    assert len(rec) == len(record)
    # Printed precision (simulate.CSV_DECIMALS): gyro 10 decimals of deg/s, accel 8 of m/s^2,
    # time 6 of s, temperature 3 of deg C; rounding is at most half a unit of the last
    # decimal; increments = rate x 0.01 s. A 1e-3 relative slack covers float64 round-off.
    half_gyro_rad = math.radians(0.5e-10) * 0.01 * 1.001
    np.testing.assert_allclose(rec.dtheta_rad, record.dtheta_rad, rtol=0, atol=half_gyro_rad)
    np.testing.assert_allclose(rec.dv_mps, record.dv_mps, rtol=0, atol=0.5e-8 * 0.01 * 1.001)
    np.testing.assert_allclose(rec.time_s, record.time_s, rtol=0, atol=0.5e-6 * 1.001)
    np.testing.assert_allclose(rec.temperature_c, record.temperature_c, atol=0.5e-3 * 1.001)
    np.testing.assert_array_equal(rec.sequence, np.arange(len(record)))
    np.testing.assert_array_equal(rec.extra["note_x"], record.extra["note_x"])
    assert rec.period_s == 0.01
    assert session.latitude_deg == 48.5 and session.heading_ref_deg == 33.0
    assert session.serial == CFG.serial and session.start_utc == CFG.start_utc
    assert session.rate_hz == 100.0


@pytest.mark.parametrize("decimals", [6, 3])
def test_period_without_a_rate_line_is_the_mean_step(decimals: int) -> None:
    # 75 Hz printed with 6 decimals (steps 0.013333 and 0.013334 s) or 3 (0.013 and 0.014 s),
    # and no '# rate_hz:' line: the mean of the steps within a quarter period of the median
    # is the period to within the rounding of the four times that bound its steps (the
    # ends and the gap's two sides, half a decimal each) over their number; the median
    # alone was off by up to half a decimal (2.5 % at 3 decimals). The gap stays out of it.
    n = 1500
    t = np.delete(np.arange(1, n + 1) / 75.0, [700, 701, 702])
    rows = [f"{x:.{decimals}f},0.001,0.002,0.003,0.01,0.02,9.81,30.0" for x in t]
    text = "\n".join(["time_s,gyro_x_dps,gyro_y_dps,gyro_z_dps,acc_x_mps2,acc_y_mps2,"
                      "acc_z_mps2,temp_c", *rows]) + "\n"
    rec, diag, session = decode_text(text.encode(), name="r.csv")
    bound_s = 4 * 0.5 * 10.0 ** -decimals / (n - 5)  # 1495 one-period steps
    assert abs(rec.period_s - 1 / 75.0) <= bound_s
    assert session.rate_hz == pytest.approx(75.0, rel=1.001 * bound_s * 75.0)
    assert [(f.kind, f.count) for f in diag.faults] == [("gap", 3)]


GOOD = (
    "# unit: BINS-TEK\n"
    "# rate_hz: 100\n"
    "time_s;gyro_x_dps;gyro_y_dps;gyro_z_dps;acc_x_mps2;acc_y_mps2;acc_z_mps2;temp_c\n"
    "0,01;0,000123;0,004167;0,003433;0,0012;-0,0009;9,8155;31,25\n"
    "0,02;0,000123;0,004167;0,003433;0,0012;-0,0009;9,8155;31,25\n"
    "0,03;0,000123;0,004167;0,003433;0,0012;-0,0009;9,8155;31,25\n"
    "0,06;0,000123;0,004167;0,003433;0,0012;-0,0009;9,8155;31,25\n"
)


def test_small_export_values_and_gap() -> None:
    rec, diag, session = decode_text(GOOD.encode(), name="g.csv")
    assert session.unit == "BINS-TEK"
    np.testing.assert_allclose(rec.dtheta_rad[0], np.radians([0.000123, 0.004167, 0.003433]) * 0.01)
    np.testing.assert_allclose(rec.dv_mps[0], [0.000012, -0.000009, 0.098155])
    np.testing.assert_array_equal(rec.sequence, [0, 1, 2, 5])
    assert [(f.kind, f.line, f.seq_first, f.seq_last, f.count) for f in diag.faults] == [
        ("gap", 7, 3, 4, 2)
    ]


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        (GOOD.replace(";acc_z_mps2", ""), r"line 3: header row lacks column\(s\) acc_z_mps2"),
        (GOOD.replace("0,02;0,000123", "0,02;0,00x123"),
         r"line 5: column gyro_x_dps: expected a number, got '0,00x123'"),
        (GOOD.replace("0,03;", "0,015;"), r"line 6: column time_s: expected a time after 0\.02"),
        (GOOD.replace(";31,25\n0,03", "\n0,03"),
         r"line 5: expected 8 fields .* got 7 \(column temp_c\)"),
        (GOOD.replace("# rate_hz: 100", "# rate_hz: fast"),
         r"line 2: metadata rate_hz: expected a number"),
        ("# unit: X\n", "no header row"),
    ],
)
def test_bad_text_names_line_and_column(text: str, pattern: str) -> None:
    with pytest.raises(DumpFormatError, match=pattern):
        decode_text(text.encode(), name="b.csv")


def test_psins_real_file() -> None:
    rec, diag, session = decode_psins(PSINS.read_bytes(), name=PSINS.name)
    assert len(rec) == 184_718  # SOURCE.md: 184,718 data rows
    assert session.latitude_deg == 34.246048 and session.longitude_deg == 108.909664
    assert session.height_m == 380.0
    assert session.heading_ref_deg == pytest.approx(90.6, abs=1e-12)  # -(-90.6) mod 360
    assert session.rate_hz == 100.0
    # first data row "0 0 2 0 0 80": 2 x 0.1 arcsec; 80 x 125 ug*s with g = 9.780327
    np.testing.assert_allclose(rec.dtheta_rad[0], [0, 0, 2 * 0.1 * math.pi / 648000], rtol=1e-15)
    np.testing.assert_allclose(rec.dv_mps[0], [0, 0, 80 * 125e-6 * 9.780327], rtol=1e-15)
    assert rec.time_s[0] == 0.01 and rec.time_s[-1] == pytest.approx(1847.18, abs=1e-9)
    # SOURCE.md's whole-record means (printed to 3 decimals of deg/h and 5 of m/s^2)
    dur = len(rec) * rec.period_s
    w_dph = np.degrees(rec.dtheta_rad.sum(axis=0) / dur) * 3600
    np.testing.assert_allclose(w_dph, [-12.271, 0.438, 8.357], atol=0.0005 + 1e-9)
    assert np.linalg.norm(rec.dv_mps.sum(axis=0) / dur) == pytest.approx(9.79548, abs=0.5e-5)


def test_psins_bad_row_names_line() -> None:
    lines = PSINS.read_text().split("\n")[:40]
    lines[20] = "0 0 x 0 0 80"
    with pytest.raises(DumpFormatError, match=r"line 21: column gz: expected an integer count"):
        decode_psins("\n".join(lines).encode(), name="p.imu")


def test_detect_forms(record) -> None:
    raw_bin, _ = encode_bin(record)
    assert detect_form(raw_bin) == "bin"
    assert detect_form(encode_csv(record, csv_metadata(CFG)).encode()) == "text"
    assert detect_form(GOOD.split("\n", 2)[2].encode()) == "text"  # header row, no metadata
    assert detect_form(PSINS.read_bytes()[:5000]) == "psins"
    with pytest.raises(DumpFormatError, match="empty file"):
        detect_form(b"", name="e")
    with pytest.raises(DumpFormatError, match="line 1: text that is not a known dump"):
        detect_form(b"hello world\n1 2 3\n")
    no_sync = np.random.default_rng(2).integers(0, 0xAA, 5000, dtype=np.uint8).tobytes()
    with pytest.raises(DumpFormatError, match="not a dump: no frame sync"):
        detect_form(b"\x00" + no_sync)
