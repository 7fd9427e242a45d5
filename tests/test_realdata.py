"""A real recording nobody here wrote: the PSINS laser-gyro unit on a parked vehicle.

sample_logs/psins-lasergyro (its README and SOURCE.md): about 31 min at 100 Hz, latitude
34.246 deg, heading about 90.6 deg (Y axis pointing east), gusts and people rocking the vehicle.
Nobody knows its true biases, so the checks are self-consistency: the disturbed seconds are
found and left out, the methods agree on the vertical axis, the gyros and accelerometers give
back the Earth rate, the latitude and gravity, and the east-pointing heading is handled.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader
from support.sample_data import PSINS_IMU as PSINS

from pipeline.core.units import DPH_PER_RADPS
from pipeline.ingest.stage import ingest
from pipeline.nav.earth import RATE_RADPS, gravity_mps2

METHODS = ("controlled", "traditional", "direct")


@pytest.fixture(scope="module")
def processed(tmp_path_factory) -> tuple[subprocess.CompletedProcess, dict[str, dict[str, str]]]:
    tmp = tmp_path_factory.mktemp("realdata")
    archive = tmp / "lasergyro.mcap"
    ingest(PSINS, archive)
    out = tmp / "lasergyro.processed.mcap"
    proc = subprocess.run([sys.executable, "-m", "pipeline", "process", str(archive), "-o",
                           str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    with open(out, "rb") as fh:
        meta = {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}
    return proc, meta


def _estimate(meta: dict, method: str, axis: str) -> tuple[float, float]:
    rec = meta[f"gyro_bias.{method}"]
    return float(rec[f"{axis}_dph"]), float(rec[f"sigma_{axis}_dph"])


def test_disturbed_seconds_are_found_and_left_out(processed) -> None:
    proc, meta = processed
    p = meta["processing"]
    # SOURCE.md: 73 % of the 1-s blocks are quiet at the 7.9 deg/h threshold.
    assert 0.65 < float(p["quiet_fraction"]) < 0.80
    assert int(p["disturbed_blocks"]) > 300
    # The first 300 s are the most disturbed; alignment + control start in a quiet window.
    assert int(p["span_first_sample"]) >= 300 * 100
    assert "the estimators use the quiet ones" in proc.stdout
    assert "quietest 120 s" in proc.stdout


def test_methods_agree_on_the_vertical_axis(processed) -> None:
    _, meta = processed
    z = {m: _estimate(meta, m, "z") for m in METHODS}
    for a in METHODS:
        for b in METHODS:
            if a < b:
                (za, sa), (zb, sb) = z[a], z[b]
                assert abs(za - zb) < math.hypot(sa, sb), (a, z[a], b, z[b])


def test_methods_agree_on_the_horizontal_axes_too(processed) -> None:
    # The disturbances are motions that come back: leaving their seconds out of a 60 s mean
    # keeps only the slow return and biased the direct X estimate by 0.3 deg/h (1.9 combined
    # sigma from the controlled one). With whole-window means the methods agree within their
    # combined 1 sigma, as the vertical axis must (the criterion): the direct and
    # controlled estimates share their window's gyro noise, so their difference is much
    # smaller than that.
    _, meta = processed
    for axis in "xy":
        est = {m: _estimate(meta, m, axis) for m in METHODS}
        for a in METHODS:
            for b in METHODS:
                if a < b:
                    (ea, sa), (eb, sb) = est[a], est[b]
                    assert abs(ea - eb) < math.hypot(sa, sb), (axis, a, est[a], b, est[b])


def test_heading_east_and_small_rlg_biases(processed) -> None:
    # A laser-gyro unit of this class has biases of a few 0.01 deg/h. Had the PSINS yaw
    # (counter-clockwise) been taken as our heading, the X and Y estimates would carry the
    # horizontal Earth rate, 12.4 deg/h; a 1 deg heading error would put 0.2 deg/h into Y.
    _, meta = processed
    for method in ("controlled", "traditional"):
        for axis in "xyz":
            bias, sigma = _estimate(meta, method, axis)
            assert abs(bias) < max(0.5, 3 * sigma), (method, axis, bias, sigma)
    assert float(meta["session"]["heading_ref_deg"]) == pytest.approx(90.6)


def test_earth_rate_latitude_and_gravity_come_back(processed) -> None:
    proc, meta = processed
    p = meta["processing"]
    earth_dph = RATE_RADPS * DPH_PER_RADPS
    # |mean w| over the quiet seconds: biases of ~0.1 deg/h and the 0.1 deg tilts of the
    # vehicle allow ~1 %; SOURCE.md's own 5-min windows give 14.97-14.99.
    assert float(p["check.earth_rate_dph"]) == pytest.approx(earth_dph, abs=0.2)
    # asin(w.f / |w||f|): 0.1 deg/h of vertical-axis error moves it by 0.5 deg.
    assert float(p["check.latitude_from_gyro_deg"]) == pytest.approx(34.246, abs=0.5)
    g = float(gravity_mps2(math.radians(34.246048), 380.0))
    # Accelerometer biases of ~100 ug (0.001 m/s^2) at most for this class.
    assert float(p["check.gravity_from_accel_mps2"]) == pytest.approx(g, abs=2e-3)
    assert "Earth rate" in proc.stdout and "latitude" in proc.stdout


def test_the_accelerometers_white_noise_is_resolved_attitude_by_attitude(processed) -> None:
    # The unit's bumps tilt it (3-4 mg steps on X and Y between its quiet runs): those axes are
    # analysed attitude by attitude, over the quiet seconds of the whole span, which the notes
    # say. Every accelerometer's white noise is then resolved (0.061, 0.045, 0.035 m/s/sqrt(h)).
    # Joined across the steps and over the calibration's 931 s alone, X and Y left no white
    # part, only upper bounds of 0.14 and 0.13 (the bounded path itself:
    # tests/nav/test_noise.py, an accelerometer of quantization alone).
    proc, meta = processed
    p, noise = meta["processing"], meta["noise"]
    assert "stand in more than one attitude: X 17" in proc.stdout
    assert "the noise terms take the quiet seconds of the whole span" in proc.stdout
    assert "no white noise found" not in proc.stdout
    for axis in "xyz":
        assert noise[f"accel_vrw_{axis}_mpsph_resolved"] == "true", axis
        assert 0.02 < float(p[f"check.vrw_{axis}_mpsh"]) < 0.1, axis


def test_the_white_noise_of_the_sigmas_is_the_certificates_n(processed) -> None:
    # One truth (issue 29): the processing's white levels (which set every 1 sigma) and the
    # noise record's N (the certificate's) are the same estimate; the two records convert it
    # from SI with the same factors in another order, so they agree to float rounding (1e-15),
    # where the two fits this record had before differed by up to 3.6x (gyro X 0.0187 against
    # 0.067 deg/sqrt(h)).
    _, meta = processed
    for axis in "xyz":
        assert float(meta["processing"][f"check.arw_{axis}_dpsh"]) == pytest.approx(
            float(meta["noise"][f"gyro_arw_{axis}_dpsh"]), rel=1e-14)
        assert float(meta["processing"][f"check.vrw_{axis}_mpsh"]) == pytest.approx(
            float(meta["noise"][f"accel_vrw_{axis}_mpsph"]), rel=1e-14)


def test_the_fit_leaves_out_the_dither_and_follows_the_gyro_deviation(processed) -> None:
    # The record's short taus carry a bump at 0.1-0.2 s and a -1 slope to ~1 s (dither,
    # resampling filters) the five terms lack; the chi-square rule leaves the bump's rise
    # (0.01-0.08 s) out, and the fit then passes its test on every axis (with IEEE 952 Annex
    # C's sinusoid where a line makes it pass from a shorter start: gyro Y's from the bump's
    # peak, 0.16 s). On gyros X and Y and accelerometers X and Y the fitted deviation is then
    # within 25 % of the measured one, or inside its 68 % band, at every tau from 1 s to the
    # longest (issue 29); before, it was 3x the measured deviation at 10-80 s on the gyros, and
    # 1.4-1.6x at 1-5 s on these accelerometers before the line.
    _, meta = processed
    noise, allan = meta["noise"], meta["allan"]
    taus = np.array(json.loads(allan["taus_s"]))
    for sensor in ("gyro", "accel"):
        for axis in "xyz":
            assert noise[f"{sensor}_fit_ok_{axis}"] == "true", (sensor, axis)
            assert float(noise[f"{sensor}_fit_chi2_dof_{axis}"]) > 0.0
            assert float(noise[f"{sensor}_fit_tau_min_s_{axis}"]) >= 0.16  # the rise left out
            # to the longest tau, or an axis analysed attitude by attitude to its own (its
            # measured series null beyond: accelerometers X and Y, 164 s of 655 s)
            unit = "dph" if sensor == "gyro" else "ug"
            held = taus[np.isfinite(np.array(json.loads(allan[f"{sensor}_adev_{axis}_{unit}"]),
                                             dtype=float))]
            assert float(noise[f"{sensor}_fit_tau_max_s_{axis}"]) == held[-1]
            assert held[-1] == (163.84 if (sensor, axis) in (("accel", "x"), ("accel", "y"))
                                else taus[-1])
    for key in ("gyro_{}_x_dph", "gyro_{}_y_dph", "accel_{}_x_ug", "accel_{}_y_ug"):
        adev, lo, hi, model = (np.array(json.loads(allan[key.format(k)]), dtype=float)
                               for k in ("adev", "adev_lo", "adev_hi", "model_adev"))
        sel = (taus >= 1.0) & np.isfinite(adev)
        ok = (np.abs(model / adev - 1.0) <= 0.25) | ((model >= lo) & (model <= hi))
        assert ok[sel].all(), (key, taus[sel][~ok[sel]], (model / adev)[sel])
