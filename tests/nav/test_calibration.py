"""calibrate(): the process stage's one call, end to end on simulated records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.core.errors import PipelineError
from pipeline.core.site import Site
from pipeline.nav import calibration
from pipeline.nav.calibration import calibrate
from pipeline.nav.earth import RATE_RADPS
from pipeline.nav.gains import DEFAULT_GAINS
from pipeline.nav.settings import CalibrationSettings
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record


def _run(cfg: SimConfig, **kw):
    rec, truth = simulate_record(cfg)
    heading = kw.pop("heading", cfg.heading_deg)
    site = Site(cfg.latitude_deg, cfg.longitude_deg, cfg.height_m, heading)
    cal = calibrate(rec.dtheta_rad, rec.dv_mps, period_s=rec.period_s, site=site,
                    settings=CalibrationSettings(**kw))
    return cal, np.asarray(truth["effective_gyro_bias_dph"])


def test_calibrate_heading_30_with_tilt_auto_gains() -> None:
    cfg = SimConfig(duration_s=420.0, seed=21, heading_deg=30.0, pitch_deg=3.0, roll_deg=-2.0,
                    gyro_bias_dph=(0.5, -1.5, 2.0))
    cal, truth = _run(cfg)
    assert set(cal.estimates) == {"controlled", "traditional", "direct"}
    for name, est in cal.estimates.items():
        assert est is not None
        # 4 sigma (the controlled estimate's transient undone, so its sigma alone).
        assert np.all(np.abs(est.bias_dph - truth) < 4 * est.sigma_dph), name
    # Auto gains stay in docs/method.md §4's usable range.
    om, zeta, tau = cal.loop
    assert cal.gains_auto and 0.1 - 1e-3 <= om <= 0.5 + 1e-3 and 0.7 <= zeta <= 1.0
    # One batched call: free (0) and controlled (1) over 360 s at 10 Hz.
    assert cal.nav.velocity_enu_mps.shape == (2, 3600, 2)
    # The controlled 60 s window lies inside the control span after alignment.
    ctl = cal.estimates["controlled"]
    assert 60.0 <= ctl.window_start_s < ctl.window_end_s <= 120.0 + 1e-9
    # In-sample verification helps for every estimate of biases of 0.5-2 deg/h.
    assert all(r.speed > 1.0 for r in cal.verification.ratio.values())


def test_earth_rate_and_latitude_self_check() -> None:
    # Zero biases: |mean w| is the Earth rate 15.041 deg/h and asin(w.f/|w||f|) the latitude,
    # up to the noise of a 300 s mean (0.01 deg/sqrt(h) / sqrt(300 s) = 0.035 deg/h per axis:
    # 0.2 % of |w|, and 0.035/15.04 rad = 0.13 deg of latitude; 4 sigma bounds).
    cfg = SimConfig(duration_s=300.0, seed=2, gyro_bias_dph=(0.0, 0.0, 0.0),
                    accel_bias_ug=(0.0, 0.0, 0.0), heading_deg=90.6, latitude_deg=34.25)
    cal, _ = _run(cfg, gains=DEFAULT_GAINS)
    assert cal.earth_rate_dph == pytest.approx(RATE_RADPS * 180 / math.pi * 3600, abs=0.14)
    assert cal.latitude_from_gyro_deg == pytest.approx(34.25, abs=0.55)


def test_gyrocompass_without_heading_warns() -> None:
    cfg = SimConfig(duration_s=200.0, seed=3)
    with pytest.warns(UserWarning, match="east gyro bias"):
        cal, _ = _run(cfg, heading=None, gains=DEFAULT_GAINS)
    # The gyrocompassed heading absorbs the east (X, heading north) bias of 1.0 deg/h:
    # H_hat - H = -beta_E / (Omega cos L) = -1.0 / 8.46 rad = -6.8 deg; 60 s of ARW 0.01
    # deg/sqrt(h) give 0.077 deg/h of east-gyro noise, 0.5 deg of heading: 2 deg is 4 sigma.
    err_deg = (math.degrees(cal.heading_ref_rad) - cfg.heading_deg + 180.0) % 360.0 - 180.0
    omega_cos_dph = RATE_RADPS * 180 / math.pi * 3600 * math.cos(math.radians(55.75))
    assert cal.warnings
    assert err_deg == pytest.approx(-math.degrees(1.0 / omega_cos_dph), abs=2.0)


def test_too_short_record_is_a_pipeline_error() -> None:
    cfg = SimConfig(duration_s=100.0, seed=3)
    with pytest.raises(PipelineError, match="align_s \\+ control_s"):
        _run(cfg, gains=DEFAULT_GAINS)


@pytest.mark.parametrize("chunk", [1, 700, 1 << 20])
def test_quiet_seconds_in_chunks_are_the_per_second_all(monkeypatch, chunk) -> None:
    # The per-second "all samples quiet" flags of the traditional fit, made QUIET_CHUNK
    # samples at a time (chunks of 1 s, 7 s and the whole span at 100 Hz), against the
    # definition: a second is quiet when every 1-s block its samples fall in is. The span
    # starts mid-block (sample 6050) so seconds straddle two flag blocks.
    rng = np.random.default_rng(2)
    flags = rng.random(200) > 0.2
    start, stop, per_s = 6050, 19_999, 100
    per_sample = flags[np.minimum(np.arange(start, stop) // 100, len(flags) - 1)]
    k = (stop - start) // per_s
    want = per_sample[:k * per_s].reshape(k, per_s).all(axis=1)
    monkeypatch.setattr(calibration, "QUIET_CHUNK", chunk)
    got = calibration._quiet_seconds(flags, 100, start, stop, per_s)
    assert got.dtype == bool and np.array_equal(got, want)
    assert 0 < got.sum() < k  # both kinds of second occur
