"""Motion detection: injected motion in a simulated record, and the real PSINS record
(sample_logs/psins-lasergyro/, SOURCE.md there)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from support.sample_data import PSINS_IMU as PSINS

from pipeline.nav.motion import detect_motion
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record


def load_psins(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Tiny PSINS loader: cumulative-rounded counts, gyro 0.1 arcsec, accel 125 ug*s, g 9.780327."""
    rows = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("%")]
    data = np.array([r.split() for r in rows[3:]], dtype=float)
    return data[:, :3] * (0.1 / 206264.806), data[:, 3:] * (125e-6 * 9.780327)


def test_injected_motion_is_found() -> None:
    cfg = SimConfig(duration_s=120.0, seed=4)
    rec, _ = simulate_record(cfg)
    dth, dv = rec.dtheta_rad.copy(), rec.dv_mps.copy()
    # A 3-s tilt step about X of 0.05 deg at 40-43 s (half-sine rate, peak 94 deg/h) ...
    k = np.arange(4000, 4300)
    rate = np.deg2rad(0.05) * np.pi / (2 * 3.0) * np.sin(np.pi * (k - 4000) / 300)
    dth[k, 0] += rate * rec.period_s
    # ... and a push: 0.1 m/s^2 along Y for 2 s at 90-92 s.
    dv[9000:9200, 1] += 0.1 * rec.period_s
    rep = detect_motion(dth, dv, period_s=rec.period_s)
    bad = set(np.flatnonzero(~rep.quiet))
    assert {40, 41, 42} <= bad and {90, 91} <= bad
    # Nothing else: the noise (1-s rate norm ~1 deg/h) is far below 7.9 deg/h.
    assert bad <= {39, 40, 41, 42, 43, 89, 90, 91, 92}
    assert max(e - s for s, e in rep.spans_s) >= 46.0


def test_quiet_record_is_all_quiet() -> None:
    rec, _ = simulate_record(SimConfig(duration_s=60.0, seed=5, heading_deg=30.0, pitch_deg=2.0))
    rep = detect_motion(rec.dtheta_rad, rec.dv_mps, period_s=rec.period_s)
    assert not rep.moved and rep.spans_s == [(0.0, 60.0)]


def test_psins_record_quiet_spans() -> None:
    # SOURCE.md: 1-s blocks against the median; the record's own quietest half-minute has a
    # 1-s rate noise of 2.0 deg/h on its noisiest axis (Y), so the threshold is 4.594 x 2.0 =
    # 9.2 deg/h (above the 7.9 deg/h floor): 75 % quiet, longest quiet runs 720-775 s and
    # 1458-1513 s.
    dth, dv = load_psins(PSINS)
    rep = detect_motion(dth, dv, period_s=0.01)
    assert rep.rate_threshold_dph == pytest.approx(9.16, abs=0.01)
    assert rep.force_threshold_ug == 5000.0
    assert rep.quiet_fraction == pytest.approx(0.75, abs=0.01)
    longest = sorted(rep.spans_s, key=lambda s: s[0] - s[1])[:2]
    assert longest == [(720.0, 775.0), (1458.0, 1513.0)]
