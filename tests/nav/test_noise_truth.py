"""Fitted IEEE 952 terms against the simulator's truth (issue 13: N within 5 %, K and B within
25 %, Q within 20 %), on two short records that put each term where it dominates."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.archive.metadata import noise_values
from pipeline.nav.noise import analyse_noise
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

#: Short taus: 600 s at 100 Hz. The dithered counter's angle error is white with variance Q^2
#: (pipeline.sim.noise), so 3 Q^2 / tau^2 holds from the first tau; Q^2 = 0.52 x the per-sample
#: white-noise variance (ARW 0.01 deg/sqrt(h): 2.9e-7 rad per sample; VRW 0.03 m/s/sqrt(h):
#: 5e-5 m/s), so 3 Q^2 / tau^2 is 61 % of the first tau's Allan variance and dominates it.
SHORT = SimConfig(duration_s=600.0, seed=3, gyro_quantization_urad=0.21,
                  accel_quantization_mps=3.6e-5)
#: Long taus at 1 Hz, 200,000 s (the Allan variance is scale-free in time, so a low rate
#: makes the long taus cheap): white up to ~3 s, the flicker floor from ~3 s to ~1,200 s, the
#: rate random walk above, as the truth puts B and K relative to N on both sensors.
LONG = SimConfig(duration_s=200_000.0, rate_hz=1.0, seed=2, arw_dpsh=0.002,
                 gyro_bias_instability_dph=0.1, gyro_bias_rw_dph_per_sqrt_h=0.2, vrw_mpsh=0.0035,
                 accel_bias_instability_ug=5.0, accel_bias_rw_ug_per_sqrt_h=10.0,
                 flicker_tau_min_s=1.0, temp_noise_c=0.0)


def _values(cfg: SimConfig) -> dict[str, float | bool]:
    rec, _ = simulate_record(cfg)
    return noise_values(analyse_noise(rec.dtheta_rad, rec.dv_mps, rec.period_s))


@pytest.fixture(scope="module")
def short_values() -> dict[str, float | bool]:
    return _values(SHORT)


@pytest.fixture(scope="module")
def long_values() -> dict[str, float | bool]:
    return _values(LONG)


def _check(values: dict[str, float | bool], stem: str, truth: float, rtol: float) -> None:
    for a in "xyz":
        key = stem.format(a=a)
        assert values[f"{key}_resolved"] is True, key
        assert values[key] == pytest.approx(truth, rel=rtol), key


def test_quantization_within_20_percent(short_values) -> None:
    # The fit's own 68 % interval is ~1 % wide here (60,000 samples at the first taus), so
    # 20 % is the tolerance with a wide margin, not a loose statistical one.
    _check(short_values, "gyro_quantization_{a}_urad", 0.21, 0.20)
    _check(short_values, "accel_quantization_{a}_mps", 3.6e-5, 0.20)


def test_white_noise_within_5_percent(short_values) -> None:
    # Statistical error of N over 60,000 samples ~0.3 %; 5 % is the tolerance.
    _check(short_values, "gyro_arw_{a}_dpsh", 0.01, 0.05)
    _check(short_values, "accel_vrw_{a}_mpsph", 0.03, 0.05)


def test_bias_instability_within_25_percent(long_values) -> None:
    # The flicker floor spans 2.5 decades of tau; B is within 2 % over 4 seeds x 6 axes.
    _check(long_values, "gyro_bias_instability_{a}_dph", 0.1, 0.25)
    _check(long_values, "accel_bias_instability_{a}_ug", 5.0, 0.25)


def test_rate_random_walk_within_25_percent(long_values) -> None:
    # K dominates from ~1,200 s to the longest tau (65,536 s): ~150 record lengths of its
    # crossover tau; over 4 seeds x 6 axes the largest error seen was 16 %.
    _check(long_values, "gyro_rrw_{a}_dphpsh", 0.2, 0.25)
    _check(long_values, "accel_rrw_{a}_ugpsh", 10.0, 0.25)


def test_absent_terms_are_bounds_not_measurements(short_values, long_values) -> None:
    # No rate ramp in either record and no random walk in the short one: bounds, flagged.
    for values, stems in ((long_values, ("gyro_rate_ramp_{a}_dphph", "accel_rate_ramp_{a}_ugph")),
                          (short_values, ("gyro_rrw_{a}_dphpsh", "accel_rrw_{a}_ugpsh"))):
        for stem in stems:
            for a in "xyz":
                key = stem.format(a=a)
                assert values[f"{key}_resolved"] is False
                assert values[f"{key}_lo"] == 0.0 and values[key] == values[f"{key}_hi"] >= 0.0


def test_rate_ramp_is_found() -> None:
    # 1 h at 10 Hz with a ramp of 20 deg/h per h: R tau / sqrt(2) passes the white level
    # (0.6 deg/h / sqrt(tau)) near 100 s, so R dominates the last octaves.
    cfg = SimConfig(duration_s=3600.0, rate_hz=10.0, seed=4, gyro_rate_ramp_dphph=20.0,
                    accel_rate_ramp_ugph=2000.0)
    values = _values(cfg)
    _check(values, "gyro_rate_ramp_{a}_dphph", 20.0, 0.25)
    _check(values, "accel_rate_ramp_{a}_ugph", 2000.0, 0.25)


def test_new_terms_keep_the_other_draws() -> None:
    # Turning flicker, ramp and temperature terms on adds exactly their series to the gyro
    # increments: the white noise, random walk and temperature draws are unchanged (records
    # made before these terms existed stay the same).
    base = SimConfig(duration_s=50.0, seed=9, gyro_bias_rw_dph_per_sqrt_h=0.1)
    more = dataclasses.replace(base, gyro_bias_instability_dph=0.3, gyro_rate_ramp_dphph=2.0,
                               gyro_temp_coeff_dph_per_c=(0.1, -0.2, 0.05))
    r0, t0 = simulate_record(base, bias_series=True)
    r1, t1 = simulate_record(more, bias_series=True)
    added = (t1["gyro_bias_series_dph"] - t0["gyro_bias_series_dph"]) / (180 / np.pi * 3600)
    np.testing.assert_allclose(r1.dtheta_rad - r0.dtheta_rad, added * r0.period_s, rtol=0,
                               atol=1e-18)
    np.testing.assert_array_equal(r1.dv_mps, r0.dv_mps)
    np.testing.assert_array_equal(r1.temperature_c, r0.temperature_c)


def test_quantized_increments_are_whole_steps() -> None:
    cfg = SimConfig(duration_s=10.0, gyro_quantization_urad=0.5, accel_quantization_mps=1e-4)
    rec, _ = simulate_record(cfg)
    steps = rec.dtheta_rad / (np.sqrt(6.0) * 0.5e-6)
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    steps = rec.dv_mps / (np.sqrt(6.0) * 1e-4)
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
