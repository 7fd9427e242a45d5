"""Noise analysis against the simulator's white-noise levels and a closed-form Allan deviation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.nav.noise import allan_deviation, analyse_noise, noise_levels, noise_levels_of
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record


@pytest.mark.parametrize("seed", [1, 2])
def test_noise_levels_recover_simulated_arw_vrw(seed: int) -> None:
    # 600 s at 100 Hz: the white level is fitted over ~11 octaves; its statistical error is
    # ~2 % (60,000 samples), so 10 % is > 4 sigma and still catches a factor-of-sqrt(2) slip.
    cfg = SimConfig(duration_s=600.0, seed=seed, arw_dpsh=0.01, vrw_mpsh=0.03,
                    gyro_bias_dph=(5.0, -3.0, 8.0))
    rec, _ = simulate_record(cfg)
    nl = noise_levels(rec.dtheta_rad, rec.dv_mps, rec.period_s)
    np.testing.assert_allclose(nl.arw_dpsh, 0.01, rtol=0.10)
    np.testing.assert_allclose(nl.vrw_mpsh, 0.03, rtol=0.10)


def test_white_level_robust_to_cumulative_quantisation_and_drift() -> None:
    # Cumulative rounding to 1 arcsec (10x the PSINS quantum) plus a slow drift: quantisation
    # goes to the tau^-2 term and the drift to the tau^0/tau^1 terms, N stays within 10 %.
    cfg = SimConfig(duration_s=900.0, seed=3, arw_dpsh=0.01)
    rec, _ = simulate_record(cfg)
    q_rad = 1.0 / 206264.806
    t = np.arange(len(rec)) * rec.period_s
    drift = (1e-7 * np.sin(2 * np.pi * t / 900.0))[:, None] * rec.period_s  # rad/s * s
    cum = np.round(np.cumsum(rec.dtheta_rad + drift, axis=0) / q_rad)
    inc = np.diff(np.concatenate([np.zeros((1, 3)), cum]), axis=0) * q_rad
    an = analyse_noise(inc, rec.dv_mps, rec.period_s)
    nl = noise_levels_of(an)
    np.testing.assert_allclose(nl.arw_dpsh, 0.01, rtol=0.10)
    # The single-sample noise is dominated by the quantum (the raw ADEV at 10 ms is > 3x N).
    assert math.sqrt(an.allan.avar[0, 0] * an.allan.taus_s[0]) > 3 * nl.arw_radpss[0]


def test_allan_deviation_of_white_noise_is_n_over_sqrt_tau() -> None:
    # Closed form: ADEV(tau) = N / sqrt(tau) for white rate noise of density N.
    rng = np.random.default_rng(7)
    period_s, n_rt = 0.01, 2e-5
    inc = rng.standard_normal(200_000) * n_rt * math.sqrt(period_s) + 3e-4 * period_s
    taus, adev = allan_deviation(inc, period_s, np.array([0.01, 0.1, 1.0]))
    # Relative error of the overlapping ADEV ~ sqrt(m/(3N)) (edf ~ 1.5 N/m): 1.3 % at tau = 1 s,
    # so 5 % is ~4 sigma at the longest tau.
    np.testing.assert_allclose(adev, n_rt / np.sqrt(taus), rtol=0.05)


def test_the_levels_are_the_ieee_952_white_terms() -> None:
    # One truth (issue 29): the white level the sigmas use is the N of the IEEE 952 fit, the
    # same float, resolved on a white-noise record; where N is not resolved the level is the
    # term's upper bound and flagged (tests/nav/test_noise_truth.py checks the bounds).
    cfg = SimConfig(duration_s=600.0, seed=4, arw_dpsh=0.01, vrw_mpsh=0.03)
    rec, _ = simulate_record(cfg)
    an = analyse_noise(rec.dtheta_rad, rec.dv_mps, rec.period_s)
    nl = noise_levels(rec.dtheta_rad, rec.dv_mps, rec.period_s)
    assert not nl.arw_bounded.any() and not nl.vrw_bounded.any()
    assert list(nl.arw_radpss) == [ax.white.value for ax in an.gyro]
    assert list(nl.vrw_mpss) == [ax.white.value for ax in an.accel]


def test_an_accelerometer_with_no_white_noise_gets_its_bound_and_says_so() -> None:
    # Quantization alone (the simulator's dithered counter, Q = 30 um/s) and no white noise:
    # the fit finds Q (seeds 3-5: within 0.3 %; 1 % here) and no white part, and the white
    # level the sigmas use is its upper bound, flagged and said: above 0 (a 0 would drop the
    # accelerometer term from the controlled sigma), and by its definition N^2 / tau under the
    # measured AVAR's upper band at every tau (every other term only adds to it).
    from pipeline.nav.calibration import _noise_warnings

    rec, _ = simulate_record(SimConfig(duration_s=600.0, seed=3, vrw_mpsh=0.0,
                                       accel_quantization_mps=3e-5))
    an = analyse_noise(rec.dtheta_rad, rec.dv_mps, rec.period_s)
    nl = noise_levels_of(an)
    assert nl.vrw_bounded.all() and not nl.arw_bounded.any()
    taus = an.allan.taus_s
    for i, ax in enumerate(an.accel):
        assert ax.quantization.resolved
        assert ax.quantization.value == pytest.approx(3e-5, rel=0.01)
        assert nl.vrw_mpss[i] > 0
        assert np.all(nl.vrw_mpss[i] ** 2 / taus <= ax.avar_hi * (1 + 1e-12))
    (line,) = _noise_warnings(nl)
    assert line.startswith("accelerometer X, Y, Z: no white noise found")
