"""Verification: removing a good estimate shrinks the free-inertial errors; a wrong one not."""

from __future__ import annotations

import math

import numpy as np

from pipeline.core.site import Position
from pipeline.nav.alignment import level
from pipeline.nav.verify import verify
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

LAT, LON, H_M = math.radians(55.75), math.radians(37.62), 156.0


def test_true_bias_gives_large_ratio_and_wrong_sign_makes_it_worse() -> None:
    cfg = SimConfig(duration_s=1260.0, seed=3, gyro_bias_dph=(1.0, -0.8, 1.2))
    rec, truth = simulate_record(cfg)
    c_ref = level(rec.dv_mps[:6000], heading_ref_rad=0.0)
    true_b = np.asarray(truth["effective_gyro_bias_dph"])
    ver = verify(rec.dtheta_rad[6000:], rec.dv_mps[6000:], period_s=rec.period_s,
                 position=Position(LAT, LON, H_M), c_ref=c_ref, heading_ref_rad=0.0,
                 estimates_dph={"truth": true_b, "flipped": -true_b, "tenth_off": 0.9 * true_b})
    # Before: free mode with ~1 deg/h: dV ~ R eps (1 - cos nu t) reaches ~20-30 m/s by 1200 s
    # (a quarter of the Schuler period); after removing the truth only noise is left
    # (ARW 0.01 deg/sqrt(h): ~0.3 m/s), so the ratio is >> 10.
    assert ver.before.max_speed_mps > 10.0
    assert ver.ratio["truth"].speed > 20.0
    assert ver.ratio["truth"].heading > 20.0
    assert ver.ratio["truth"].position > 10.0
    # A 10 % error leaves ~10 % of the errors: ratio about 10 (noise adds or subtracts a bit).
    assert 5.0 < ver.ratio["tenth_off"].speed < 20.0
    # Doubling the error (sign flip) roughly doubles the speed error: ratio ~ 0.5 < 1.
    assert ver.ratio["flipped"].speed < 0.7
    assert ver.duration_s == 1200.0
