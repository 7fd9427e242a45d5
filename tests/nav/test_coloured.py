"""The 1 sigma budget: closed-form floors and the exact variances of the coloured terms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.core.units import DPH_PER_RADPS
from pipeline.nav.coloured import (
    adjoint_gains,
    attitude_floors,
    coloured_sigma,
    flicker_poles,
    flicker_rate,
    flicker_variance,
    random_walk_variance,
    sigma_budget,
    window_mean_shapes,
)
from pipeline.nav.earth import RATE_RADPS
from pipeline.nav.rotations import dcm_from_euler


def test_heading_floor_is_earth_rate_cos_lat_per_radian_on_the_east_axis() -> None:
    # Issue 13: about 0.22 deg/h per degree at 34 deg. Heading 0: body X points east, so the
    # whole floor is on X; heading 90: body Y points east and carries it.
    lat = math.radians(34.0)
    expected = RATE_RADPS * math.cos(lat) * math.radians(1.0) * DPH_PER_RADPS
    assert expected == pytest.approx(0.2176, abs=1e-4)
    f0 = attitude_floors(dcm_from_euler(0.0, 0.0, 0.0), lat, math.radians(1.0), 0.0)
    np.testing.assert_allclose(f0["heading_reference"] * DPH_PER_RADPS, [expected, 0, 0],
                               atol=1e-12)
    f90 = attitude_floors(dcm_from_euler(math.radians(90.0), 0.0, 0.0), lat,
                          math.radians(1.0), 0.0)
    np.testing.assert_allclose(f90["heading_reference"] * DPH_PER_RADPS, [0, expected, 0],
                               atol=1e-12)


def test_levelling_floor_is_earth_rate_times_bias_over_g() -> None:
    # A level error Phi = b / g moves the subtracted Earth rate by W sin L Phi on the
    # horizontal axes and W cos L Phi on the vertical one.
    lat = math.radians(55.75)
    tilt = 100e-6 * 9.80665 / 9.81
    f = attitude_floors(np.eye(3), lat, 0.0, tilt)["levelling"]
    w = RATE_RADPS
    np.testing.assert_allclose(f, [w * math.sin(lat) * tilt, w * math.sin(lat) * tilt,
                                   w * math.cos(lat) * tilt], rtol=1e-12)


def test_budget_total_is_the_root_sum_of_squares_and_names_the_dominant() -> None:
    b = sigma_budget(np.array([0.03, 0.03, 0.03]), {"rate_random_walk": [0.04, 0.01, 0.0]},
                     {"heading_reference": np.array([0.0, 0.0, 0.1]) / DPH_PER_RADPS})
    np.testing.assert_allclose(b.total_dph, [0.05, math.hypot(0.03, 0.01), math.hypot(0.03, 0.1)])
    assert b.dominant == ["rate_random_walk", "white", "heading_reference"]


def test_flicker_floor_of_the_gauss_markov_sum() -> None:
    # The sum of Gauss-Markov processes has the flicker Allan floor (2 ln 2 / pi) B^2 inside
    # its band: checked on the mean Allan variance at tau = 32 s of 40 realisations (1 s grid,
    # poles 1 s .. 4096 s); 10 % covers the scatter (~5 %) and the ripple of the sum.
    rng = np.random.default_rng(3)
    b = 1e-6
    x = flicker_rate(rng, 8192, 1.0, b, 1.0, 4096.0, leading=(40,))
    m = 32
    means = x[:, : (8192 // m) * m].reshape(40, -1, m, 3).mean(axis=2)
    avar = 0.5 * np.mean(np.diff(means, axis=1) ** 2)
    assert avar == pytest.approx(2 * math.log(2) / math.pi * b * b, rel=0.10)


def test_adjoint_gains_equal_the_forward_propagation() -> None:
    # y = sum_k M_k x_(k+1), x_(k+1) = A x_k + D u_k from 0: the adjoint's gains applied to u
    # give the same y as propagating u forward (to rounding).
    rng = np.random.default_rng(5)
    n, k_steps = 8, 60
    a = np.eye(n) + 0.05 * rng.standard_normal((n, n))
    d = rng.standard_normal((n, 3))
    m = rng.standard_normal((k_steps, 4, n))
    u = rng.standard_normal((k_steps, 3))
    x = np.zeros(n)
    y = np.zeros(4)
    for k in range(k_steps):
        x = a @ x + d @ u[k]
        y += m[k] @ x
    g = adjoint_gains(a, d, m)
    np.testing.assert_allclose(np.einsum("kja,ka->j", g, u), y, rtol=1e-10, atol=1e-12)


def test_random_walk_variance_of_the_window_mean_is_the_closed_form() -> None:
    # The mean of u over K steps of a random walk from 0: sum_l ((K - l) / K)^2 k^2 step
    # = k^2 step (K + 1)(2K + 1) / (6 K), on each axis alone.
    k_steps, step, kk = 400, 1.0, np.array([2e-7, 0.0, 1e-7])
    g = np.zeros((k_steps, 3, 3))
    g[:, 0, 0] = g[:, 2, 2] = 1.0 / k_steps
    var = random_walk_variance(g, step, kk)
    closed = (k_steps + 1) * (2 * k_steps + 1) / (6 * k_steps) * step
    np.testing.assert_allclose(var, [kk[0] ** 2 * closed, 0.0, kk[2] ** 2 * closed], rtol=1e-12)


def test_flicker_variance_is_the_quadratic_form_of_its_covariance() -> None:
    # g^T R g with R the explicit covariance of the Gauss-Markov sum (variance b^2 ln 10 / pi
    # per pole, autocorrelation phi^|i - l|): the filter form equals it to rounding.
    rng = np.random.default_rng(2)
    k_steps, step = 90, 1.0
    b = np.array([1e-6, 3e-7, 0.0])
    g = rng.standard_normal((k_steps, 2, 3))
    lag = np.abs(np.subtract.outer(np.arange(k_steps), np.arange(k_steps)))
    r = sum(np.exp(-step / tau) ** lag for tau in flicker_poles(step, step, k_steps * step, 10.0))
    r = r * math.log(10.0) / math.pi
    direct = np.einsum("mja,mn,nja->j", g * b**2, r, g)
    np.testing.assert_allclose(flicker_variance(g, step, b), direct, rtol=1e-10)


def test_exact_sigmas_match_realisations_of_the_processes() -> None:
    # The processes the simulator and the old Monte Carlo realised (flicker_rate with ratio 10;
    # a cumulated white rate), 3000 realisations of y = sum G u: their std agrees with the
    # exact 1 sigma within 3.5 std errors of a std (1/sqrt(2 x 3000) = 1.3 % each).
    rng = np.random.default_rng(11)
    k_steps, step, n_real = 300, 1.0, 3000
    g = rng.standard_normal((k_steps, 2, 3)) / k_steps
    b = np.array([1e-6, 5e-7, 2e-7])
    kk = np.array([2e-8, 1e-8, 3e-8])
    exact = coloured_sigma(g, step, b, kk)
    u_b = flicker_rate(rng, k_steps, step, b, step, k_steps * step, ratio=10.0,
                       leading=(n_real,))
    u_k = np.cumsum(rng.standard_normal((n_real, k_steps, 3)) * (kk * math.sqrt(step)), axis=1)
    for name, u in (("bias_instability", u_b), ("rate_random_walk", u_k)):
        mc = np.einsum("kja,rka->rj", g, u).std(axis=0) * DPH_PER_RADPS
        np.testing.assert_allclose(mc, exact[name], rtol=3.5 / math.sqrt(2 * n_real))


def _axis_with(terms: dict[str, tuple[float, bool, float]]):
    """An AxisNoise whose coloured coefficients c (squared terms), resolved flags and
    Satterthwaite nu are given per term name; every other term zero."""
    from pipeline.nav.noise_terms import TERMS, AxisNoise, FitRange, NoiseTerm

    coeffs = np.zeros(5)
    made = {}
    for j, name in enumerate(TERMS):
        c, resolved, nu = terms.get(name, (0.0, False, 0.0))
        coeffs[j] = c
        made[name] = NoiseTerm(math.sqrt(c), 0.0, math.sqrt(c), resolved, nu)
    return AxisNoise(**made, bias_instability_tau_s=100.0, coefficients=coeffs,
                     edf=np.ones(3), dominant=np.zeros(3, np.int64), avar_lo=np.zeros(3),
                     avar_hi=np.zeros(3),
                     fit=FitRange(1.0, 4.0, 1.0, 1, True, tuple(n for n in TERMS if n in terms)))


def test_budget_counts_resolved_terms_whole_and_unresolved_ones_shrunk_by_their_nu():
    # The sigma budget's coloured terms (calibration._coloured_terms): a resolved coefficient
    # c counts whole; an unresolved one at c nu / (nu + 2), the least-mean-square-error
    # multiple of an estimate of variance 2 c^2 / nu, so nothing when the fit left the term
    # out (nu = 0, the usual white-noise record of benchmarks/accuracy.py); a rate ramp joins
    # K as the random walk of equal Allan variance at the longest tau (R^2 tau^2 / 2 =
    # K^2 tau / 3).
    from pipeline.nav.calibration import _coloured_terms
    from pipeline.nav.noise import NoiseAnalysis

    b2, k2, r2 = 4e-14, 9e-18, 1e-22
    gyro = (_axis_with({"bias_instability": (b2, True, 30.0),
                        "rate_random_walk": (k2, False, 8.0)}),
            _axis_with({"bias_instability": (b2, False, 2.0),
                        "rate_random_walk": (k2, False, 0.5)}),
            _axis_with({"rate_ramp": (r2, True, 20.0)}))
    terms = NoiseAnalysis(allan=None, gyro=gyro, accel=gyro, max_tau_s=1000.0)  # type: ignore[arg-type]
    got = _coloured_terms(terms)
    assert got is not None
    b, k = got
    np.testing.assert_allclose(b, [math.sqrt(b2), math.sqrt(0.5 * b2), 0.0], rtol=1e-15)
    np.testing.assert_allclose(k, [math.sqrt(0.8 * k2), math.sqrt(0.2 * k2),
                                   math.sqrt(1.5 * r2 * 1000.0)], rtol=1e-15)
    left_out = _axis_with({"bias_instability": (b2, False, 0.0),
                           "rate_random_walk": (k2, False, 0.0)})
    white = NoiseAnalysis(allan=None, gyro=(left_out,) * 3, accel=gyro, max_tau_s=1000.0)  # type: ignore[arg-type]
    assert _coloured_terms(white) is None


def test_window_means_of_one_pole_and_a_walk_match_their_closed_forms() -> None:
    # One pole (tau_min = tau_max): the means of e^(-|s-t|/tau) over a window of length L have
    # variance 2 tau^2 (L/tau - 1 + e^(-L/tau)) / L^2, and over two disjoint windows covariance
    # tau^2 (1 - e^(-L1/tau)) (1 - e^(-L2/tau)) e^(-gap/tau) / (L1 L2) (times the pole's
    # ln(ratio) / pi). The walk's mean over [a, b] is W at the midpoint plus the spread within:
    # variance a + L/3 per unit K^2, and with a later window's mean covariance (a + b) / 2.
    tau, ratio = 7.0, 3.0
    first, end = np.array([2.0, 15.0, 40.0]), np.array([9.0, 30.0, 41.5])
    flick, walk = window_mean_shapes(first, end, tau, tau, ratio)
    length = end - first
    c = math.log(ratio) / math.pi
    var = 2 * tau**2 * (length / tau - 1 + np.exp(-length / tau)) / length**2 * c
    np.testing.assert_allclose(np.diag(flick), var, rtol=1e-12)
    cross = (tau**2 * (1 - np.exp(-length[0] / tau)) * (1 - np.exp(-length[2] / tau))
             * np.exp(-(first[2] - end[0]) / tau) / (length[0] * length[2]) * c)
    assert flick[0, 2] == pytest.approx(cross, rel=1e-12)
    assert flick[2, 0] == flick[0, 2]
    np.testing.assert_allclose(np.diag(walk), first + length / 3, rtol=1e-12)
    assert walk[0, 1] == pytest.approx((first[0] + end[0]) / 2, rel=1e-12)
    assert walk[1, 2] == pytest.approx((first[1] + end[1]) / 2, rel=1e-12)


def test_window_means_of_the_simulators_flicker_match_its_realisations() -> None:
    # The simulator's flicker (flicker_rate, ratio 3 from 1 s to the span) at 0.1-s samples:
    # sample covariance of 400 realisations' window means against the closed form. 400
    # realisations leave a covariance entry uncertain by about sqrt(2 / 400) = 7 % of the
    # variances' scale: 25 % bounds fail by chance far less than once in 10^4 runs.
    period, span = 0.1, 120.0
    n = int(span / period)
    first = np.array([0.0, 10.0, 60.0, 100.0])
    end = np.array([5.0, 20.0, 62.0, 120.0])
    rng = np.random.default_rng(31)
    rates = flicker_rate(rng, n, period, 1.0, 1.0, span, leading=(400,))[..., 0]
    means = np.stack([rates[:, int(a / period):int(b / period)].mean(axis=1)
                      for a, b in zip(first, end, strict=True)], axis=1)
    flick, _ = window_mean_shapes(first, end, 1.0, span)
    sample = np.cov(means, rowvar=False)
    scale = math.sqrt(np.outer(np.diag(flick), np.diag(flick)).max())
    np.testing.assert_allclose(sample, flick, atol=0.25 * scale)
