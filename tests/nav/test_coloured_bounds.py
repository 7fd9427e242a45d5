"""The bounds of the coloured terms from the still positions' own Allan variance.

A simulated still record with a known accelerometer bias instability (the simulator's
Gauss-Markov flicker, the model the bound assumes) cut into 10-s positions: the bound lies at
or above the truth on every axis (it is the smallest over the taus of a 97.5 % upper bound, so
a case below the truth is a few-% event; 18 cases), and close to it where the flicker
dominates the positions' noise (accelerometer: 0.664 B = 199 micro-g against a white 22
micro-g at 5 s): within 1.5x, the EDF of 60 positions at the longest tau giving an upper factor
near 1.15 in deviation.
"""

from __future__ import annotations

import numpy as np

from pipeline.core.units import MPS2_PER_UG
from pipeline.nav.coloured_bounds import position_bounds
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

B_TRUE_UG = 300.0


def test_the_bound_holds_the_true_bias_instability_and_is_close_to_it() -> None:
    ratios = []
    for seed in range(6):
        cfg = SimConfig(duration_s=600.0, seed=seed, accel_bias_instability_ug=B_TRUE_UG)
        rec, _ = simulate_record(cfg)
        n = int(round(10.0 / cfg.period_s))
        spans = [(a, a + n) for a in range(0, len(rec.dv_mps) - n + 1, n)]
        bounds = position_bounds(rec.dtheta_rad, rec.dv_mps, cfg.period_s, spans, 1.0,
                                 cfg.duration_s)
        ratios.append(bounds.accel_bi_mps2 / MPS2_PER_UG / B_TRUE_UG)
        # the white gyros bound their walk and flicker at finite levels, never below zero
        assert np.all(np.isfinite(bounds.gyro_rrw_radps_sqrts))
        assert np.all(bounds.gyro_bi_radps > 0.0)
    ratios = np.concatenate(ratios)
    assert np.all(ratios >= 1.0), ratios
    assert np.all(ratios <= 1.5), ratios


def test_no_position_long_enough_bounds_nothing() -> None:
    dth = np.zeros((10, 3))
    bounds = position_bounds(dth, dth, 0.01, [(0, 1), (3, 4)], 1.0, 10.0)
    assert np.all(np.isinf(bounds.accel_bi_mps2)) and np.all(np.isinf(bounds.gyro_rrw_radps_sqrts))
