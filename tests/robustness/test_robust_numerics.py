"""Numerics (issue 8): non-finite values in CRC-valid frames, and the geometry sweep.

* NaN/inf increments in frames whose CRC checks out are reported (``bad_value``) and dropped by
  ingest; the archive holds only finite samples; ``process`` fills the one-sample holes and
  estimates as usual, so nothing non-finite reaches the navigator.
* Latitude 0, +80, -80, -34 (southern hemisphere) and headings 0/90/180/270 deg: a 300 s record
  (align 60 s, control 60 s, default gains) through ingest and ``process``; the
  ``gyro_bias.direct`` and ``gyro_bias.controlled`` records lie within 4 sigma of the
  simulator's effective bias on every axis.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.archive.reader import ArchiveReader
from pipeline.core.session import Session
from pipeline.ingest.dumpformat import FRAME_SIZE
from pipeline.ingest.stage import ingest
from pipeline.process.stage import ProcessOptions, process
from pipeline.sim.config import SimConfig
from pipeline.sim.encode import fill_crc, record_to_frames
from pipeline.sim.record import simulate_record

DURATION_S = 300.0
OPTIONS = dict(align_s=60.0, control_s=60.0)  # default gains
# 4 sigma: a correct estimator misses by more on one of 6 (axis, method) values in a case with
# probability ~4e-4 (Gaussian); every case below uses the same noise seed, see the sweep test.
N_SIGMA = 4.0


def _session(cfg: SimConfig) -> Session:
    return Session(latitude_deg=cfg.latitude_deg, heading_ref_deg=cfg.heading_deg,
                   height_m=cfg.height_m)


def _estimates(archive: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    meta = ArchiveReader(archive).metadata()
    out = {}
    for method in ("direct", "controlled"):
        rec = meta[f"gyro_bias.{method}"]
        out[method] = (np.array([float(rec[f"{a}_dph"]) for a in "xyz"]),
                       np.array([float(rec[f"sigma_{a}_dph"]) for a in "xyz"]))
    return out


# --- NaN / inf in CRC-valid frames -----------------------------------------------------------

BAD = ((1000, "dtheta_rad", 1, np.nan), (15000, "dv_mps", 2, np.inf),
       (22222, "dv_mps", 0, -np.inf))


def test_non_finite_frames_are_reported_dropped_and_never_navigated(tmp_path: Path) -> None:
    cfg = SimConfig(duration_s=DURATION_S)
    rec, truth = simulate_record(cfg)
    frames = record_to_frames(rec)
    for i, field, axis, value in BAD:
        frames[field][i, axis] = value
    fill_crc(frames)  # the CRC is valid: only the values are wrong
    dump = tmp_path / "nan.bin"
    dump.write_bytes(frames.tobytes())

    result = ingest(dump, tmp_path / "nan.mcap", session=_session(cfg))
    bad = [f for f in result.diagnostics.faults if f.kind == "bad_value"]
    assert [(f.offset, f.seq_first, f.seq_last) for f in bad] == [
        (i * FRAME_SIZE, i, i) for i, *_ in BAD]
    assert result.samples == len(rec) - len(BAD)
    reader = ArchiveReader(tmp_path / "nan.mcap")
    imu = reader.read_imu()
    assert np.isfinite(imu["angular_velocity_radps"]).all()
    assert np.isfinite(imu["linear_acceleration_mps2"]).all()
    assert not set(imu["sequence"].tolist()) & {i for i, *_ in BAD}
    log = reader.read_topic("/ingest/log")
    assert list(log["function"]).count("bad_value") == len(BAD)

    out = tmp_path / "nan.p.mcap"
    processed = process(tmp_path / "nan.mcap", out, ProcessOptions(**OPTIONS))
    assert processed.span.filled_samples == len(BAD)  # the holes were filled, not navigated
    eff = np.array(truth["effective_gyro_bias_dph"])
    for method, (bias, sigma) in _estimates(out).items():
        assert np.isfinite(bias).all() and np.isfinite(sigma).all(), method
        assert (np.abs(bias - eff) < N_SIGMA * sigma).all(), (method, bias, eff, sigma)


# --- latitude and heading sweep --------------------------------------------------------------

GEOMETRIES = [(55.75, 0.0), (0.0, 0.0), (80.0, 0.0), (-80.0, 0.0), (-34.0, 0.0),
              (55.75, 90.0), (55.75, 180.0), (55.75, 270.0)]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[float, float], dict]:
    d = tmp_path_factory.mktemp("sweep")
    out = {}
    for lat, hdg in GEOMETRIES:
        cfg = SimConfig(duration_s=DURATION_S, latitude_deg=lat, heading_deg=hdg)
        rec, truth = simulate_record(cfg)
        frames = record_to_frames(rec)
        fill_crc(frames)
        name = f"lat{lat:+.0f}_hdg{hdg:03.0f}"
        (d / f"{name}.bin").write_bytes(frames.tobytes())
        ingest(d / f"{name}.bin", d / f"{name}.mcap", session=_session(cfg))
        process(d / f"{name}.mcap", d / f"{name}.p.mcap", ProcessOptions(**OPTIONS))
        out[(lat, hdg)] = {"truth": np.array(truth["effective_gyro_bias_dph"]),
                           "est": _estimates(d / f"{name}.p.mcap")}
    return out


@pytest.mark.parametrize("lat,hdg", GEOMETRIES)
@pytest.mark.parametrize("method", ["direct", "controlled"])
def test_estimate_within_4_sigma_at_every_latitude_and_heading(sweep, lat, hdg, method) -> None:
    r = sweep[(lat, hdg)]
    bias, sigma = r["est"][method]
    err = bias - r["truth"]
    assert (np.abs(err) < N_SIGMA * sigma).all(), (
        f"lat {lat} hdg {hdg} {method}: bias {bias} truth {r['truth']} sigma {sigma}")


@pytest.mark.parametrize("method", ["direct", "controlled"])
def test_estimates_do_not_depend_on_the_geometry(sweep, method) -> None:
    """Every case draws the same body-frame noise (seed 1), so a correct product gives the same
    body-axis estimate everywhere, up to what does change with the geometry: the accelerometer
    biases' levelling leakage (docs/method.md §5, (Omega sinL da/g) ~ 0.0012 deg/h per 100 ug, here
    < 0.001 deg/h) and the float32 rounding of the Earth-rate increments (~1e-6 deg/h). Any
    error in an Earth-rate or heading term would show as a fraction of Omega = 15 deg/h; 0.01
    deg/h is ~1/8 sigma of the 60 s estimates."""
    ref = sweep[GEOMETRIES[0]]["est"][method][0]
    for geom in GEOMETRIES[1:]:
        diff = sweep[geom]["est"][method][0] - ref
        assert np.abs(diff).max() < 0.01, (geom, method, diff)
