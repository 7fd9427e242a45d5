"""The simulator against closed forms: it is the oracle of every other test, so it is tested alone.

Real files only: dumps are written to tmp_path and read back with struct / plain text parsing.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from pipeline.core.errors import PipelineError
from pipeline.core.units import DPH_PER_RADPS
from pipeline.nav.allan import edf_oadev
from pipeline.nav.earth import RATE_RADPS, gravity_mps2
from pipeline.nav.rotations import dcm_from_euler
from pipeline.sim.config import PRESETS, SimConfig, config_from_options, parse_misalign
from pipeline.sim.encode import CSV_DECIMALS, csv_metadata, encode_bin, write_bin, write_csv
from pipeline.sim.faults import FaultSpec
from pipeline.sim.record import simulate_record

REPO = Path(__file__).resolve().parents[2]
FRAME_STRUCT = struct.Struct("<2sBBIQ3f3fhHII")
QUIET = dict(arw_dpsh=0.0, vrw_mpsh=0.0, temp_noise_c=0.0)


def earth_rate_body_closed_form(lat_deg: float, heading_deg: float, pitch_deg: float,
                                roll_deg: float) -> np.ndarray:
    """w_ie^b = C_n^b (0, Omega cos L, Omega sin L), written out independently of the code."""
    c = dcm_from_euler(*np.radians([heading_deg, pitch_deg, roll_deg]))
    lat = math.radians(lat_deg)
    return c.T @ np.array([0.0, RATE_RADPS * math.cos(lat), RATE_RADPS * math.sin(lat)])


def overlapping_adev(increments: np.ndarray, period_s: float, tau_s: float) -> np.ndarray:
    """Overlapping Allan deviation of the mean rate at tau, per column, from increments."""
    m = int(round(tau_s / period_s))
    theta = np.concatenate([np.zeros((1, increments.shape[1])), np.cumsum(increments, axis=0)])
    d2 = theta[2 * m:] - 2.0 * theta[m:-m] + theta[:-2 * m]
    return np.sqrt(np.mean(d2**2, axis=0) / (2.0 * tau_s**2))


# --- physics ------------------------------------------------------------------------------------


@pytest.mark.parametrize("heading_deg,pitch_deg,roll_deg", [(0, 0, 0), (37, 3, -4), (250, -2, 5)])
def test_mean_gyro_rate_is_earth_rate_plus_bias(heading_deg, pitch_deg, roll_deg):
    cfg = SimConfig(duration_s=20, heading_deg=heading_deg, pitch_deg=pitch_deg,
                        roll_deg=roll_deg, gyro_bias_dph=(1.0, -0.8, 1.2), **QUIET)
    rec, truth = simulate_record(cfg)
    expected = earth_rate_body_closed_form(55.75, heading_deg, pitch_deg, roll_deg)
    expected += np.array(cfg.gyro_bias_dph) / DPH_PER_RADPS
    # Increments are exactly w T each sample: only float64 rounding (~1e-21 rad/s) separates them.
    np.testing.assert_allclose(rec.gyro_rate_radps.mean(axis=0), expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(truth["effective_gyro_bias_dph"], cfg.gyro_bias_dph, atol=1e-12)


def test_level_north_earth_rate_components():
    # Level, heading north: X (right) = East sees nothing, Y = North sees Omega cos L,
    # Z = Up sees Omega sin L (docs/method.md §1).
    cfg = SimConfig(duration_s=5, gyro_bias_dph=(0, 0, 0), **QUIET)
    rec, _ = simulate_record(cfg)
    lat = math.radians(55.75)
    np.testing.assert_allclose(rec.gyro_rate_radps.mean(axis=0),
                               [0.0, RATE_RADPS * math.cos(lat), RATE_RADPS * math.sin(lat)],
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("heading_deg,pitch_deg,roll_deg", [(0, 0, 0), (37, 3, -4)])
def test_mean_specific_force_is_normal_gravity(heading_deg, pitch_deg, roll_deg):
    cfg = SimConfig(duration_s=20, heading_deg=heading_deg, pitch_deg=pitch_deg,
                        roll_deg=roll_deg, accel_bias_ug=(0, 0, 0), height_m=156.0, **QUIET)
    rec, _ = simulate_record(cfg)
    g = float(gravity_mps2(math.radians(55.75), 156.0))
    mean_f = rec.specific_force_mps2.mean(axis=0)
    # The unit is fixed to the Earth, so f^b is constant along the sensor axes and dv/T = f^b
    # exactly; float64 rounding of 9.8 m/s^2 is ~2e-15, so 1e-12 m/s^2 is generous.
    assert abs(np.linalg.norm(mean_f) - g) < 1e-12
    c = dcm_from_euler(*np.radians([heading_deg, pitch_deg, roll_deg]))
    np.testing.assert_allclose(mean_f, c.T @ np.array([0.0, 0.0, g]), rtol=0, atol=1e-12)


def test_effective_bias_includes_scale_and_misalignment():
    scale = (300.0, -200.0, 500.0)
    mis = parse_misalign("1e-4,-2e-4,3e-4,0,-1e-4,2e-4", "--gyro-misalign-rad")
    cfg = SimConfig(duration_s=5, heading_deg=30, gyro_scale_ppm=scale, gyro_misalign_rad=mis,
                        accel_scale_ppm=(100.0, 0.0, -50.0), **QUIET)
    rec, truth = simulate_record(cfg)
    w_b = earth_rate_body_closed_form(55.75, 30, 0, 0)
    expected_radps = (np.array(cfg.gyro_bias_dph) / DPH_PER_RADPS
                      + (np.diag(np.array(scale) * 1e-6) + np.array(mis)) @ w_b)
    np.testing.assert_allclose(np.array(truth["effective_gyro_bias_dph"]) / DPH_PER_RADPS,
                               expected_radps, rtol=0, atol=1e-15)
    # What a static direct average sees: mean gyro - w_ie^b (docs/method.md §3, direct average).
    np.testing.assert_allclose(rec.gyro_rate_radps.mean(axis=0) - w_b, expected_radps,
                               rtol=0, atol=1e-12)
    # Accel: Z scale -50 ppm of g = -0.49 mg on top of the 80 ug bias.
    g = truth["gravity_mps2"]
    assert truth["effective_accel_bias_ug"][2] == pytest.approx(80.0 - 50e-6 * g / 9.80665e-6,
                                                                abs=1e-9)


def test_noise_matches_arw_and_vrw():
    # 3000 s gives M = 3000 independent 1 s clusters; the relative std of the overlapping
    # Allan deviation of white noise is <= 1/sqrt(2 (M-1)) = 1.3 %, so 5 % (well inside the 10 %
    # the brief asks) is 3.9 sigma. Biases and the T^2 terms are constant and drop out.
    cfg = SimConfig(duration_s=3000, arw_dpsh=0.01, vrw_mpsh=0.03, seed=7)
    rec, _ = simulate_record(cfg)
    adev_g = overlapping_adev(rec.dtheta_rad, rec.period_s, 1.0)  # rad/s at tau = 1 s
    adev_a = overlapping_adev(rec.dv_mps, rec.period_s, 1.0)  # m/s^2
    arw_radpss = 0.01 * math.pi / 180 / 60  # white rate noise: ADEV(1 s) = ARW in rad/sqrt(s)
    vrw_mpss = 0.03 / 60
    np.testing.assert_allclose(adev_g / arw_radpss, 1.0, atol=0.05)
    np.testing.assert_allclose(adev_a / vrw_mpss, 1.0, atol=0.05)
    # Per-sample std: ARW sqrt(T) rad (1.6e-7 rad at 0.01 deg/sqrt(h), 100 Hz); 300k samples
    # estimate a std to 0.13 %, so 1 %.
    resid = rec.dtheta_rad - rec.dtheta_rad.mean(axis=0)
    np.testing.assert_allclose(resid.std(axis=0) / (arw_radpss * 0.1), 1.0, atol=0.01)


def test_bias_random_walk_grows_as_sqrt_time():
    # Bias RW of q deg/h/sqrt(h): the record-mean offset is reported in the truth, and the
    # deviation of the final bias from the start has std q sqrt(t). Over 20 seeds of 100 s at
    # q = 3600 deg/h/sqrt(h) (= 60 deg/h/sqrt(s)) the rms at 100 s is 600 deg/h; the sample rms
    # of 20 draws scatters by 1/sqrt(40) = 16 %, so 50 % is > 3 sigma.
    ends = []
    for seed in range(20):
        cfg = SimConfig(duration_s=100, seed=seed, gyro_bias_rw_dph_per_sqrt_h=3600.0,
                            gyro_bias_dph=(0, 0, 0), **QUIET)
        rec, truth = simulate_record(cfg)
        w = rec.gyro_rate_radps - earth_rate_body_closed_form(55.75, 0, 0, 0)
        ends.append(w[-100:].mean(axis=0) * DPH_PER_RADPS)  # bias near t = 100 s, deg/h
        np.testing.assert_allclose(truth["gyro_bias_rw_mean_dph"], w.mean(axis=0) * DPH_PER_RADPS,
                                   rtol=1e-9, atol=1e-9)
    rms = np.sqrt(np.mean(np.square(ends)))
    assert rms == pytest.approx(3600.0 * math.sqrt(100 / 3600), rel=0.5)


@pytest.mark.parametrize("sensor", ["gyro", "accel"])
def test_bias_random_walk_allan_variance_is_the_closed_form(sensor):
    # The walk alone (IEEE 952 rate random walk K) against its closed form at every octave
    # tau = m T from 1 s to 1024 s, 8 records x 3 axes of 20,000 s at 1 Hz pooled. A bias held
    # over each sample and stepped by K sqrt(T) between samples has the Allan variance
    # K^2 T (2 m^2 + 1) / (6 m) exactly (each step enters the difference of the two cluster
    # means with weight (p - 1) / m in the first cluster and (m - p + 1) / m in the second),
    # which is K^2 tau / 3 + K^2 T^2 / (6 tau): the continuous sigma^2 = K^2 tau / 3 to 1 / (2
    # m^2). Tolerance: 4 sigma of the pooled mean, sigma = sqrt(2 / EDF) with EDF the sum of
    # the 24 columns' (Greenhall, alpha = -2): 0.9 % at 1 s, 28 % at 1024 s. A K off by 1 %,
    # a walk filtered or held over the wrong sample, or entering the increment integrated
    # twice (slope tau^3) fails the short taus.
    n, period_s = 20_000, 1.0
    m = 2 ** np.arange(11)
    if sensor == "gyro":
        kw = dict(gyro_bias_rw_dph_per_sqrt_h=1.0)
        k_si = 1.0 / DPH_PER_RADPS / 60.0  # rad/s per sqrt(s)
    else:
        kw = dict(accel_bias_rw_ug_per_sqrt_h=1000.0)
        k_si = 1000.0 * 9.80665e-6 / 60.0  # m/s^2 per sqrt(s)
    avar = []
    for seed in range(8):
        cfg = SimConfig(duration_s=n * period_s, rate_hz=1.0 / period_s, seed=seed, **kw,
                        **QUIET)
        rec, _ = simulate_record(cfg)
        inc = rec.dtheta_rad if sensor == "gyro" else rec.dv_mps
        avar.append([overlapping_adev(inc - inc[0], period_s, float(mi) * period_s) ** 2
                     for mi in m])
    pooled = np.asarray(avar).mean(axis=(0, 2))  # (taus,) over seeds and axes
    closed = k_si**2 * period_s * (2.0 * m**2 + 1.0) / (6.0 * m)
    edf = edf_oadev(-2, m, np.ones_like(m), n) * 24
    np.testing.assert_array_less(np.abs(pooled / closed - 1.0), 4.0 * np.sqrt(2.0 / edf))


def test_time_sequence_status_temperature():
    cfg = SimConfig(duration_s=1200, time_start_s=12.345, sequence_start=2**32 - 5,
                        temp_noise_c=0.0)
    rec, truth = simulate_record(cfg)
    n = 120_000
    assert len(rec) == n == truth["n_samples"]
    np.testing.assert_allclose(rec.time_s[[0, 1, -1]], [12.355, 12.365, 12.345 + 1200], atol=1e-9)
    np.testing.assert_array_equal(rec.sequence[:7] - (2**32 - 5), np.arange(7))  # unwrapped
    assert rec.sequence.dtype == np.int64
    assert np.all(rec.status == 0b111111)
    # Warm-up 30 -> 35 deg C, tau 600 s: at t = 600 s, 35 - 5/e.
    assert rec.temperature_c[59_999] == pytest.approx(35 - 5 / math.e, abs=1e-9)
    json.dumps(truth)  # JSON-able


def test_paper_preset_is_4250_s():
    assert PRESETS["paper"].n_samples == 425_000
    assert PRESETS["default"].rate_hz == 100.0


def test_bad_config_names_the_field():
    with pytest.raises(PipelineError, match="latitude_deg"):
        simulate_record(SimConfig(latitude_deg=95.0))
    with pytest.raises(PipelineError, match="sequence_start"):
        simulate_record(SimConfig(sequence_start=2**32))


@pytest.mark.parametrize(("field", "value", "expected"), [
    # the range each field documents (and the command line enforces), spelled out here as a
    # user reads it: open ends excluded, the unit named
    ("rate_hz", 0.0, "rate_hz=0.0: expected a finite number in (0, inf) Hz"),
    ("pitch_deg", 90.0, "pitch_deg=90.0: expected a finite number in (-90, 90) deg"),
    ("arw_dpsh", -0.01, "arw_dpsh=-0.01: expected a finite number in [0, inf) deg/sqrt(h)"),
    ("temp_start_c", 300.0, "temp_start_c=300.0: expected a finite number in [-299, 299] deg C"),
    ("gyro_rate_ramp_dphph", math.inf,
     "gyro_rate_ramp_dphph=inf: expected a finite number in (-inf, inf) deg/h per h"),
    ("longitude_deg", 400.0, "longitude_deg=400.0: expected a finite number in [-180, 360] deg"),
    ("duration_s", 0.001, "duration_s=0.001: expected a duration holding at least one sample"),
])
def test_a_number_outside_its_documented_range_is_refused(field, value, expected):
    with pytest.raises(PipelineError) as err:
        dataclasses.replace(SimConfig(), **{field: value}).validate()
    assert str(err.value) == f"simulate: {expected}"


# --- binary form --------------------------------------------------------------------------------


def test_frame_bytes_decode_with_struct(tmp_path):
    cfg = SimConfig(duration_s=0.1, sequence_start=2**32 - 3, seed=3)
    rec, _ = simulate_record(cfg)
    path = tmp_path / "u.bin"
    assert write_bin(rec, path) == []
    data = path.read_bytes()
    assert len(data) == 10 * 52
    for k in range(10):
        frame = data[52 * k:52 * (k + 1)]
        (sync, ftype, version, seq, time_us, gx, gy, gz, ax, ay, az, temp, status, reserved,
         crc) = FRAME_STRUCT.unpack(frame)
        assert (sync, ftype, version, reserved) == (b"\xaa\x44", 1, 1, 0)
        assert seq == (2**32 - 3 + k) % 2**32  # wraps to 0 at k = 3
        assert time_us == 12_345_000 + 10_000 * (k + 1)
        # f32 on the wire: exactly the float32 rounding of the float64 increment.
        assert (gx, gy, gz) == tuple(float(np.float32(v)) for v in rec.dtheta_rad[k])
        assert (ax, ay, az) == tuple(float(np.float32(v)) for v in rec.dv_mps[k])
        assert temp == round(rec.temperature_c[k] * 100)
        assert status == 0b111111
        assert crc == zlib.crc32(frame[:48])


def _frame(data: bytes, offset: int) -> tuple:
    return FRAME_STRUCT.unpack(data[offset:offset + 52])


def _crc_ok(data: bytes, offset: int) -> bool:
    return zlib.crc32(data[offset:offset + 48]) == _frame(data, offset)[-1]


ALL_FAULTS = FaultSpec(corrupt=2, drop=2, duplicate=2, garbage_bytes=11, truncate_last=True,
                           other_type=2, invalid_status=2, nan=2, bit_failed=1, resync=2,
                           seed=5)


def test_each_fault_is_at_its_reported_offset(tmp_path):
    rec, _ = simulate_record(SimConfig(duration_s=60, seed=2, sequence_start=2**32 - 3000))
    path = tmp_path / "f.bin"
    report = write_bin(rec, path, ALL_FAULTS)
    data = path.read_bytes()
    kinds = [f["kind"] for f in report]
    assert sorted(set(kinds)) == sorted(["garbage", "crc_error", "gap", "duplicate",
                                         "other_frame_type", "invalid_status", "bad_value",
                                         "resync", "truncated", "bit_failed"])
    assert kinds.count("crc_error") == 2 and kinds.count("gap") == 2
    seq0 = int(rec.sequence[0])
    lost = 0  # frames missing from the byte stream before each fault (gaps)
    dup = 0
    for f in report:
        off, first, kind = f["offset"], f["seq_first"], f["kind"]
        if kind == "garbage":
            assert off == 0 and 0xAA not in data[:f["count"]]
            assert data[f["count"]:f["count"] + 2] == b"\xaa\x44"
            continue
        if kind == "truncated":
            assert len(data) - off == f["count"] < 52 and data[off:off + 2] == b"\xaa\x44"
            assert _frame(data, off - 52)[3] == (first - 1) % 2**32
            continue
        if kind == "other_frame_type":
            assert _frame(data, off)[1] == 0x02 and _crc_ok(data, off)
            assert data[off + 52:off + 54] == b"\xaa\x44"
            continue
        if kind == "resync":
            junk = data[off:off + f["count"]]
            assert 0xAA not in junk and _crc_ok(data, off - 52)
            nxt = off + f["count"]
            assert _crc_ok(data, nxt) and _frame(data, nxt)[3] == first % 2**32
            continue
        fr = _frame(data, off)
        at = f["seq_last"] + 1 if kind == "gap" else first  # a gap reports the missing numbers
        assert fr[0] == b"\xaa\x44" and fr[3] == at % 2**32
        if kind == "crc_error":
            assert not _crc_ok(data, off)
        elif kind == "gap":
            prev = _frame(data, off - 52)
            assert _crc_ok(data, off) and _crc_ok(data, off - 52)
            assert fr[3] == (f["seq_last"] + 1) % 2**32 and prev[3] == (first - 1) % 2**32
            assert fr[4] - prev[4] == 10_000 * (f["count"] + 1)  # unit time jumps with the gap
            lost += f["count"]
        elif kind == "duplicate":
            assert data[off:off + 52] == data[off - 52:off] and _crc_ok(data, off)
            dup += 1
        elif kind == "invalid_status":
            for j in range(f["count"]):
                assert _crc_ok(data, off + 52 * j)
                assert _frame(data, off + 52 * j)[12] == f["status"] != 0b111111
            assert _frame(data, off + 52 * f["count"])[12] == 0b111111
            assert f["seq_last"] - first + 1 == f["count"]
        elif kind == "bit_failed":
            for j in range(f["count"]):
                assert _crc_ok(data, off + 52 * j)
                assert _frame(data, off + 52 * j)[12] == f["status"] == 0b1_0011_1111
            assert _frame(data, off + 52 * f["count"])[12] == 0b111111
        elif kind == "bad_value":
            assert _crc_ok(data, off)
            col = 5 if f["field"].startswith("dtheta") else 8
            assert math.isnan(fr[col + int(f["field"][-2])])
            values = fr[5:11]
            assert sum(math.isnan(v) for v in values) == 1
        # Sequence and unit time agree: both count intervals from the first sample.
        assert (fr[3] - seq0) % 2**32 == (fr[4] - 12_355_000) // 10_000
    # Byte budget: frames kept + inserted junk + the truncated tail.
    n_frames = len(rec) - lost - 1 + dup + 2  # -truncated last, +duplicates, +2 other-type
    junk = sum(f["count"] for f in report if f["kind"] in ("garbage", "resync"))
    tail = report[-1]["count"]
    assert len(data) == 52 * n_frames + junk + tail


def test_faults_never_overlap():
    rec, _ = simulate_record(SimConfig(duration_s=30, **QUIET))
    spec = dataclasses.replace(ALL_FAULTS, drop=6, invalid_status=6, corrupt=6)
    for seed in range(5):
        _, report = encode_bin(rec, dataclasses.replace(spec, seed=seed))
        spans = sorted((f["seq_first"], f["seq_last"] if f["seq_last"] is not None
                        else f["seq_first"]) for f in report if f["seq_first"] is not None)
        for (_, last), (nxt, _) in zip(spans, spans[1:], strict=False):
            assert nxt > last + 1, report


def test_too_many_faults_is_a_user_error():
    rec, _ = simulate_record(SimConfig(duration_s=1, **QUIET))
    with pytest.raises(PipelineError, match="do not fit"):
        encode_bin(rec, FaultSpec(drop=50))


def test_deterministic_bytes():
    cfg = SimConfig(duration_s=10, seed=11)
    a, fa = encode_bin(simulate_record(cfg)[0], ALL_FAULTS)
    b, fb = encode_bin(simulate_record(cfg)[0], ALL_FAULTS)
    assert a == b and fa == fb
    c, _ = encode_bin(simulate_record(dataclasses.replace(cfg, seed=12))[0], ALL_FAULTS)
    assert c != a


# --- text form ----------------------------------------------------------------------------------


def parse_text(text: str, sep: str, decimal: str) -> tuple[dict[str, str], list[str], np.ndarray]:
    meta, rows, header = {}, [], None
    for line in text.splitlines():
        if line.startswith("#"):
            key, _, value = line[1:].partition(":")
            meta[key.strip()] = value.strip()
        elif header is None:
            header = line.split(sep)
        else:
            rows.append([float(v.replace(decimal, ".")) for v in line.split(sep)])
    return meta, header, np.array(rows)


@pytest.mark.parametrize("sep,decimal", [(";", ","), (",", ".")])
def test_text_round_trip(tmp_path, sep, decimal):
    cfg = SimConfig(duration_s=3, seed=4)
    rec, _ = simulate_record(cfg)
    path = tmp_path / "u.csv"
    write_csv(rec, path, csv_metadata(cfg), sep=sep, decimal=decimal)
    meta, header, table = parse_text(path.read_text(encoding="utf-8"), sep, decimal)
    assert header == ["time_s", "gyro_x_dps", "gyro_y_dps", "gyro_z_dps", "acc_x_mps2",
                      "acc_y_mps2", "acc_z_mps2", "temp_c"]
    assert meta["rate_hz"] == "100" and float(meta["latitude_deg"]) == 55.75
    assert set(meta) == {"unit", "serial", "rate_hz", "latitude_deg", "longitude_deg",
                         "height_m", "heading_deg", "start_utc"}
    assert table.shape == (300, 8)
    # Each value is within half its last printed digit (plus float64 parse rounding).
    d = CSV_DECIMALS
    np.testing.assert_allclose(table[:, 0], rec.time_s, rtol=0, atol=0.5e-6 + 1e-12)
    np.testing.assert_allclose(table[:, 1:4], np.degrees(rec.gyro_rate_radps), rtol=0,
                               atol=0.5 * 10.0 ** -d["gyro"] + 1e-15)
    np.testing.assert_allclose(table[:, 4:7], rec.specific_force_mps2, rtol=0,
                               atol=0.5 * 10.0 ** -d["acc"] + 1e-14)
    np.testing.assert_allclose(table[:, 7], rec.temperature_c, rtol=0, atol=0.5e-3 + 1e-12)


def test_text_rejects_same_separator_and_decimal(tmp_path):
    rec, _ = simulate_record(SimConfig(duration_s=1))
    with pytest.raises(PipelineError, match="decimal"):
        write_csv(rec, tmp_path / "x.csv", {}, sep=",", decimal=",")


# --- command line -------------------------------------------------------------------------------


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline", "simulate", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join(
                              [str(REPO), os.environ.get("PYTHONPATH", "")])})


def test_cli_writes_both_forms(tmp_path):
    r = run_cli("u.bin", "--duration-s", "20", "--gyro-bias-dph", "0.5,-1,2", "--drop", "1",
                "--corrupt", "1", "--garbage-bytes", "3", "--truncate-last", "--seed", "9",
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    truth = json.loads((tmp_path / "u.bin.truth.json").read_text())
    assert truth["config"]["gyro_bias_dph"] == [0.5, -1.0, 2.0]
    assert truth["effective_gyro_bias_dph"] == pytest.approx([0.5, -1.0, 2.0], abs=1e-12)
    assert [f["kind"] for f in truth["injected_faults"]][0] == "garbage"
    assert {f["kind"] for f in truth["injected_faults"]} == {"garbage", "gap", "crc_error",
                                                             "truncated"}
    data = (tmp_path / "u.bin").read_bytes()
    assert len(data) == truth["dump"]["size_bytes"]
    # Same seed through the library gives the same bytes: the CLI is only a front end.
    cfg = config_from_options("default", {"duration_s": 20.0, "gyro_bias_dph": (0.5, -1, 2),
                                              "seed": 9})
    spec = FaultSpec(drop=1, corrupt=1, garbage_bytes=3, truncate_last=True, seed=9)
    assert encode_bin(simulate_record(cfg)[0], spec)[0] == data

    r = run_cli("u.csv", "--duration-s", "2", "--latitude-deg", "45", "--sep", ",", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    meta, header, table = parse_text((tmp_path / "u.csv").read_text(), ",", ".")
    assert meta["latitude_deg"] == "45.0" and table.shape == (200, 8)
    assert json.loads((tmp_path / "u.csv.truth.json").read_text())["dump"]["format"] == "csv"

    r = run_cli("u.csv", "--duration-s", "2", cwd=tmp_path)  # exists, no --overwrite
    assert r.returncode != 0 and "overwrite" in r.stderr and "Traceback" not in r.stderr
    r = run_cli("v.bin", "--gyro-bias-dph", "1,2", cwd=tmp_path)
    assert r.returncode != 0 and "--gyro-bias-dph" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "v.bin").exists()
