"""IEEE Std 952 terms: finite for every record length, the exact record keys, and the truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.archive.metadata import FIELDS, noise_record, noise_values, noise_values_from_record
from pipeline.core.units import DPH_PER_RADPS, RADPSS_PER_DPSH
from pipeline.nav.noise import analyse_noise
from pipeline.nav.noise_terms import TERMS
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record


def _expected_keys() -> set[str]:
    keys = {"max_tau_s"}
    for _, _, stem, unit, _ in FIELDS:
        for axis in "xyz":
            base = f"{stem}_{axis}_{unit}"
            keys |= {base, f"{base}_lo", f"{base}_hi", f"{base}_resolved"}
    return keys | _fit_keys()


def _fit_keys() -> set[str]:
    # issue 29: the fit's goodness and taus per sensor and axis.
    return {f"{sensor}_fit_{what}_{a}" for sensor in ("gyro", "accel") for a in "xyz"
            for what in ("chi2_dof", "dof", "ok", "tau_min_s", "tau_max_s", "terms")}


def test_record_has_exactly_the_issue_keys() -> None:
    # The names are spelled out here once more, independently of FIELDS, as users' scripts
    # read them (issue 13).
    stems = ["gyro_quantization_{a}_urad", "gyro_arw_{a}_dpsh", "gyro_bias_instability_{a}_dph",
             "gyro_rrw_{a}_dphpsh", "gyro_rate_ramp_{a}_dphph", "accel_quantization_{a}_mps",
             "accel_vrw_{a}_mpsph", "accel_bias_instability_{a}_ug", "accel_rrw_{a}_ugpsh",
             "accel_rate_ramp_{a}_ugph"]
    spelled = {"max_tau_s"}
    for s in stems:
        for a in "xyz":
            k = s.format(a=a)
            spelled |= {k, k + "_lo", k + "_hi", k + "_resolved"}
    spelled |= _fit_keys()
    assert _expected_keys() == spelled
    rec, _ = simulate_record(SimConfig(duration_s=10.0))
    record = noise_record(analyse_noise(rec.dtheta_rad, rec.dv_mps, rec.period_s))
    assert set(record) == spelled
    assert {record[k] for k in record if k.endswith("_resolved") or "_fit_ok_" in k} <= {
        "true", "false"}
    values = noise_values_from_record(record)
    assert all(isinstance(v, bool | str) or math.isfinite(v) for v in values.values())
    assert values == noise_values(analyse_noise(rec.dtheta_rad, rec.dv_mps, rec.period_s))


@pytest.mark.parametrize("duration_s", [0.03, 1.0, 10.0, 3600.0])
def test_no_nan_whatever_the_length(duration_s: float) -> None:
    # 3 samples, 100 samples, 10 s, 1 h at 100 Hz: every value, bound and interval finite and
    # ordered lo <= value <= hi; a term that is not resolved has lo = 0 (an upper bound).
    rec, _ = simulate_record(SimConfig(duration_s=duration_s))
    an = analyse_noise(rec.dtheta_rad, rec.dv_mps, rec.period_s)
    assert an.max_tau_s == pytest.approx(2 ** math.floor(math.log2(len(rec) // 2)) * 0.01)
    for sensor in ("gyro", "accel"):
        for ax in an.axes(sensor):
            for name in TERMS:
                t = ax.term(name)
                assert all(math.isfinite(v) for v in (t.value, t.lo, t.hi))
                assert 0.0 <= t.lo <= t.value <= t.hi
                if not t.resolved:
                    assert t.lo == 0.0 and t.value == t.hi
    for v in noise_values_from_record(noise_record(an)).values():
        assert isinstance(v, bool | str) or math.isfinite(v)


def test_noise_free_record_gives_zeros_not_nan() -> None:
    rec, _ = simulate_record(SimConfig(duration_s=5.0, arw_dpsh=0.0, vrw_mpsh=0.0))
    an = analyse_noise(rec.dtheta_rad, rec.dv_mps, rec.period_s)
    for ax in an.gyro:
        # float rounding of the constant increments leaves ~1e-12 rad/s at most.
        assert ax.white.value < 1e-9 and not ax.quantization.resolved


def test_white_level_and_interval_on_a_simulated_record() -> None:
    # 1 h at 100 Hz, ARW 0.01 deg/sqrt(h), VRW 0.03 m/s/sqrt(h): N is resolved on every axis
    # and within 5 % of the truth (its statistical error is ~0.2 %); the interval is ~0.1-1 %
    # wide, as 360,000 white samples allow.
    cfg = SimConfig(duration_s=3600.0, seed=5)
    rec, _ = simulate_record(cfg)
    an = analyse_noise(rec.dtheta_rad, rec.dv_mps, rec.period_s)
    for ax in an.gyro:
        n_dpsh = ax.white.value * 180 / math.pi * 60
        assert ax.white.resolved and n_dpsh == pytest.approx(0.01, rel=0.05)
        assert 0.0005 < (ax.white.hi - ax.white.lo) / ax.white.value < 0.02
    for ax in an.accel:
        assert ax.white.resolved and ax.white.value * 60 == pytest.approx(0.03, rel=0.05)


def test_the_chi_square_of_five_term_noise_is_calibrated() -> None:
    # Simulated five-term noise (the simulator's truth is the model): the fit's chi-square per
    # degree of freedom averages 1 and the test at 95 % passes from the first tau in 95 % of
    # the fits. 10 records x 6 axes, 300 s at 100 Hz (about 9 dof each): the mean's standard
    # error is sqrt(2 / 9 / 60) = 0.06, and the Allan estimates' own chi-square shape (few
    # EDF at the longest taus) puts it ~0.08 low (0.92 over 120 fits), so 0.75-1.25 is about
    # 3 standard errors either side; the share's standard error is 2.8 %, so >= 85 % is 3.5.
    chi2, first = [], []
    for seed in range(10):
        rec, _ = simulate_record(SimConfig(duration_s=300.0, seed=100 + seed,
                                           gyro_quantization_urad=0.21))
        an = analyse_noise(rec.dtheta_rad, rec.dv_mps, rec.period_s)
        for ax in an.gyro + an.accel:
            chi2.append(ax.fit.chi2_dof)
            first.append(ax.fit.tau_min_s == an.allan.taus_s[0] and ax.fit.ok)
            assert ax.fit.tau_max_s == an.allan.taus_s[-1] and ax.fit.dof >= 1
    assert 0.75 < sum(chi2) / len(chi2) < 1.25
    assert sum(first) / len(first) >= 0.85


@pytest.mark.parametrize("seed", [1, 2])
def test_a_dither_line_is_fitted_as_a_sinusoid_and_n_still_found(seed: int) -> None:
    # A 7.3 Hz dither of 1 urad on every gyro (a sinusoidal angle: a rate line of amplitude
    # A = 2 pi 7.3 Hz x 1 urad = 45.9 urad/s) dominates the Allan variance at 0.01-0.2 s.
    # The five terms alone fail the chi-square test there (fitted at every tau, N came out
    # +58 %; leaving those taus out, within 8 %); IEEE 952 Annex C's sinusoid joins the fit
    # from the first tau, which then passes, and gives back the line. Tolerances: the period
    # within 0.1 % (seeds 1-4: 0.04 % at most; the golden-section search resolves 0.1 % of a
    # grid step), the amplitude within 2 % (seeds 1-4: 0.9 % at most; its interval, from the
    # random terms alone, leaves out their cross term with the line, so it is not what is
    # checked), N within 3 % of the simulator's 0.01 deg/sqrt(h) (seeds 1-4: 1.5 % at most,
    # about 3 of its 68 % half-widths of 0.5 %).
    rec, _ = simulate_record(SimConfig(duration_s=600.0, seed=seed, arw_dpsh=0.01))
    t = np.arange(len(rec) + 1) * rec.period_s
    dither_rad = 1e-6 * np.sin(2.0 * np.pi * 7.3 * t)
    an = analyse_noise(rec.dtheta_rad + np.diff(dither_rad)[:, None], rec.dv_mps,
                       rec.period_s)
    for ax in an.gyro:
        assert ax.fit.ok and ax.fit.tau_min_s == an.allan.taus_s[0], ax.fit
        (line,) = [m for m in ax.markov if m.name == "sine"]
        assert line.corr_s == pytest.approx(1.0 / 7.3, rel=1e-3)
        assert line.sigma.resolved
        assert line.sigma.value == pytest.approx(2.0 * math.pi * 7.3 * 1e-6, rel=0.02)
        assert ax.white.resolved
        assert ax.white.value / RADPSS_PER_DPSH == pytest.approx(0.01, rel=0.03)
    back = noise_values_from_record(noise_record(an))
    assert back["gyro_sine_period_s_x"] == an.gyro[0].markov[-1].corr_s
    assert back["gyro_sine_amplitude_x_dph"] == pytest.approx(
        an.gyro[0].markov[-1].sigma.value * DPH_PER_RADPS, rel=1e-15)
    assert "sine" in str(back["gyro_fit_terms_x"])
    assert not any(k.startswith("accel_sine") for k in back)  # no line on the accelerometers


def test_the_chi_square_of_a_rounding_indefinite_covariance() -> None:
    # Two estimates whose covariance says they are one ([[1, 1], [1, 1]]), rounded to an
    # eigenvalue of -5e-10: a residual (1, 0) has the component 1/sqrt(2) along the estimates'
    # common direction (variance 2), chi-square 1/4; the other direction holds no variance
    # and is left out. Inverted as a variance of -5e-10 it made the statistic -1e9, clipped
    # to 0: a model 2x off at every tau of a real record (the insgpseo's gyro X, with a Markov
    # rate from its first tau) passed its test that way.
    from pipeline.nav.noise_terms import _Linear, goodness

    lin = _Linear(active=np.array([], dtype=np.int64), g=np.zeros((0, 2)),
                  cov_y=np.array([[1.0, 1.0], [1.0, 1.0 - 1e-9]]), g_free=np.zeros((0, 2)))
    chi2, dof = goodness(np.ones((2, 1)), np.array([2.0, 1.0]), np.array([1.0]), lin)
    assert dof == 2 and chi2 == pytest.approx(0.25, rel=1e-6)
