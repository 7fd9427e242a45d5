"""Temperature sensitivity, warm-up and data sufficiency against the simulator's truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.nav.thermal import needed_window_s, temperature_sensitivity, warmup_s
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

#: 30 min, warm-up 30 -> 35 deg C with a 200 s time constant, biases 0.1 / -0.2 / 0 deg/h per
#: deg C: the bias moves by up to 1 deg/h, the 1-s means scatter by 0.6 deg/h.
WARM = SimConfig(duration_s=1800.0, seed=2, gyro_temp_coeff_dph_per_c=(0.1, -0.2, 0.0),
                 temp_tau_s=200.0)


def test_sensitivity_recovers_the_coefficients_within_4_sigma() -> None:
    rec, _ = simulate_record(WARM)
    ts = temperature_sensitivity(rec.dtheta_rad, rec.temperature_c, rec.period_s)
    assert ts.resolved and ts.swing_c == pytest.approx(5.0, abs=0.1)
    assert np.all(np.abs(ts.dph_per_c - np.array([0.1, -0.2, 0.0])) < 4 * ts.sigma_dph_per_c)
    # 1 sigma ~ 0.6 deg/h / sqrt(1800) / (std of the temperature, ~1.1 deg C) ~ 0.013.
    assert np.all((ts.sigma_dph_per_c > 0.005) & (ts.sigma_dph_per_c < 0.05))


def test_a_flat_temperature_is_not_resolvable() -> None:
    rec, _ = simulate_record(SimConfig(duration_s=300.0, temp_start_c=35.0))
    ts = temperature_sensitivity(rec.dtheta_rad, rec.temperature_c, rec.period_s)
    assert not ts.resolved
    assert ts.note.startswith("not resolvable: swing ") and ts.note.endswith(" deg C")


def test_warm_up_is_found_only_where_the_bias_settles() -> None:
    # The Y bias starts 1 deg/h off and decays with 200 s: it is within 4 x the 1-min scatter
    # (0.08 deg/h) after ~300 s; without a temperature coefficient nothing settles.
    rec, _ = simulate_record(WARM)
    assert 120.0 <= warmup_s(rec.dtheta_rad, rec.period_s) <= 600.0
    plain, _ = simulate_record(SimConfig(duration_s=1800.0, seed=2))
    assert warmup_s(plain.dtheta_rad, plain.period_s) == 0.0


def test_needed_window_closed_forms() -> None:
    # White only: W0 (s / S)^2. A floor at the target: never. RRW: the smaller root.
    assert needed_window_s(0.05, 100.0, 0.1) == pytest.approx(400.0)
    assert math.isinf(needed_window_s(0.05, 100.0, 0.1, flat_dph=0.05))
    w = needed_window_s(0.05, 100.0, 0.1, rrw_dph=0.001)
    assert 0.1**2 * 100 / w + 0.001**2 * w / 100 == pytest.approx(0.05**2)
