"""IEEE 952 Annex C's correlated terms (pipeline.nav.markov_terms): their Allan variance in
closed form, its covariance against a Monte Carlo, and the fit that takes them only where a
record needs them."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from pipeline.nav.allan import AllanAccumulator, octave_max_m
from pipeline.nav.markov_terms import SERIES_BELOW, markov_column
from pipeline.nav.noise import analyse_noise
from pipeline.nav.noise_terms import covariance_basis, covariance_basis_markov, design

PERIOD_S = 0.01


def _markov_angle(rng: np.random.Generator, n: int, sigma: float, corr_s: float,
                  period_s: float = PERIOD_S) -> np.ndarray:
    """(n + 1,) a stationary first-order Markov sequence of standard deviation ``sigma`` and
    correlation time ``corr_s`` at ``period_s`` (exact AR(1) discretisation)."""
    phi = np.exp(-period_s / corr_s)
    first = rng.standard_normal() * sigma
    e = rng.standard_normal(n) * sigma * np.sqrt(1.0 - phi**2)
    rest, _ = lfilter([1.0], [1.0, -phi], e, zi=[phi * first])
    return np.concatenate([[first], rest])


def test_the_columns_have_their_power_law_limits() -> None:
    # Closed-form limits (docs/method.md): the bounded angle is white rate 2 s^2 / (T tau)
    # below T and white angle 3 s^2 / tau^2 above; the Markov rate a rate random walk
    # 2 sigma^2 tau / (3 T) below T and white rate 2 sigma^2 T / tau above. At tau = T / 1000
    # and 1000 T the next order is 1e-3 of the leading one.
    t_s = 7.0
    lo, hi = np.array([t_s / 1000.0]), np.array([1000.0 * t_s])
    assert markov_column("angle_markov", lo, t_s)[0] == pytest.approx(2.0 / (t_s * lo[0]),
                                                                       rel=2e-3)
    assert markov_column("angle_markov", hi, t_s)[0] == pytest.approx(3.0 / hi[0] ** 2,
                                                                       rel=2e-3)
    assert markov_column("markov", lo, t_s)[0] == pytest.approx(2.0 * lo[0] / (3.0 * t_s),
                                                                 rel=2e-3)
    assert markov_column("markov", hi, t_s)[0] == pytest.approx(2.0 * t_s / hi[0], rel=2e-3)
    # the series and the closed form meet where the column switches (x = 1e-2: the series'
    # first left-out term, x^6 / 80, is 1e-12 / 80 of x^2 / 3 ~ 3e-5; the closed form's
    # rounding there is ~1e-16 / 3e-5 ~ 3e-12 relative)
    x = np.array([SERIES_BELOW * (1 - 1e-9), SERIES_BELOW * (1 + 1e-9)]) * t_s
    below, above = markov_column("markov", x, t_s)
    assert below == pytest.approx(above, rel=1e-8)


@pytest.mark.parametrize("term", ["angle_markov", "markov"])
def test_the_allan_variance_of_a_markov_process_is_the_column(term: str) -> None:
    # 40 records of 2^16 samples of one Markov process (T = 0.5 s = 50 samples): the mean of
    # the octave Allan variances equals the column at every tau up to 40 s; the standard error
    # of that mean is below 3 % up to 10 s (EDF > 100 per record x 40), 8 % at 40 s, so 10 %
    # is more than 3 of them where it binds.
    rng = np.random.default_rng(3)
    n, corr_s, sigma = 1 << 16, 0.5, 2.0
    ys = []
    for _ in range(40):
        x = _markov_angle(rng, n, sigma, corr_s)
        inc = np.diff(x) if term == "angle_markov" else x[1:] * PERIOD_S
        acc = AllanAccumulator(1, PERIOD_S, octave_max_m(n))
        acc.update(inc[:, None])
        ys.append(acc.result().avar[:, 0])
    r = acc.result()
    # the sampled rate Markov's increments are x_k T, the rate held over each sample: at one
    # sample its Allan variance is sigma^2 (1 - e^{-T/corr}), not the continuous process's
    # 2 sigma^2 T / (3 corr) (50 % more), at 2 samples 13 % more, from 4 samples on within
    # 3 %: the rate's taus are compared from 4 samples (0.04 s) on
    keep = (r.taus_s <= 40.0) & ((term == "angle_markov") | (r.m >= 4))
    np.testing.assert_allclose(np.mean(ys, axis=0)[keep],
                               sigma**2 * markov_column(term, r.taus_s, corr_s)[keep],
                               rtol=0.10)


@pytest.mark.parametrize("term", ["angle_markov", "markov"])
def test_the_covariance_with_a_markov_term_against_a_monte_carlo(term: str) -> None:
    # 300 records of 8192 samples (T = 0.16 s = 16 samples): as the five-term test of
    # tests/nav/test_allan_cov.py, the sampling error of a standard deviation is ~5 % and of a
    # correlation (1 - rho^2) / sqrt(300) <= 0.06, so 15 % and 0.15 are 2.5-3 of them.
    rng = np.random.default_rng(11)
    n, reps, corr_s = 8192, 300, 0.16
    ys = []
    for _ in range(reps):
        x = _markov_angle(rng, n, 1.0, corr_s)
        inc = np.diff(x) if term == "angle_markov" else x[1:] * PERIOD_S
        acc = AllanAccumulator(1, PERIOD_S, octave_max_m(n))
        acc.update(inc[:, None])
        ys.append(acc.result().avar[:, 0])
    r = acc.result()
    emp = np.cov(np.array(ys).T)
    base = covariance_basis(r.taus_s, r.m, r.stride, n)
    basis = covariance_basis_markov(r.taus_s, r.m, r.stride, n, ((term, corr_s),), base)
    c = np.zeros(6)
    c[4 if term == "angle_markov" else 5] = 1.0
    pred = np.einsum("abjk,j,k->ab", basis, c, c)
    keep = slice(1, 10)
    sd_e, sd_p = np.sqrt(np.diag(emp))[keep], np.sqrt(np.diag(pred))[keep]
    np.testing.assert_allclose(sd_e, sd_p, rtol=0.15)
    # correlations up to m = 128 (EDF of hundreds: the Gaussian sampling error above holds;
    # at m = 256 and 512, 30-60 EDF, the estimates' correlations scatter about 3x more)
    keep = slice(1, 8)
    corr_e = (emp / np.outer(np.sqrt(np.diag(emp)), np.sqrt(np.diag(emp))))[keep, keep]
    corr_p = (pred / np.outer(np.sqrt(np.diag(pred)), np.sqrt(np.diag(pred))))[keep, keep]
    for lag in (1, 2):
        np.testing.assert_allclose(np.diag(corr_e, lag), np.diag(corr_p, lag), atol=0.15)
    # the five-term part of the basis is the record's own
    np.testing.assert_array_equal(basis[:, :, :4, :4], base)
    assert design(r.taus_s).shape[1] == 5


@pytest.mark.parametrize("seed", [0, 1])
def test_a_markov_rate_the_five_terms_cannot_follow_is_fitted_and_n_with_it(seed: int) -> None:
    # White noise N = 1e-4 rad/sqrt(s) and a Markov rate of sigma 1e-3 rad/s, T = 20 s, 1 h at
    # 100 Hz. The rate is a random walk below T and white noise of 2 sigma^2 T = (63 N)^2
    # above: the five terms pass only from tens of seconds, and alone they gave N 20-41 times
    # the truth (the rate's share). Fitted from the start it needs, the rate is found on every
    # axis: T within a factor 2 (an estimate from ~180 correlation times: 15.6-28.4 s over 24
    # axes), sigma within 25 % (it follows sqrt(T), the rate random walk 2 sigma^2 / T below T
    # being what the estimates fix best: 0.87-1.17 over those axes), and N is the white noise,
    # not the rate's: resolved, within 4 of its standard errors (the 68 % interval's
    # half-width).
    n_s, true_n, sigma, corr_s = 3600.0, 1e-4, 1e-3, 20.0
    rng = np.random.default_rng(seed)
    n = int(n_s / PERIOD_S)
    dtheta = np.column_stack([
        true_n * np.sqrt(PERIOD_S) * rng.standard_normal(n)
        + _markov_angle(rng, n - 1, sigma, corr_s) * PERIOD_S for _ in range(3)])
    dv = 1e-3 * np.sqrt(PERIOD_S) * rng.standard_normal((n, 3))
    an = analyse_noise(dtheta, dv, PERIOD_S)
    for ax in an.gyro:
        (rate,) = [t for t in ax.markov if t.name == "markov"]
        assert 0.5 * corr_s <= rate.corr_s <= 2.0 * corr_s, rate
        assert abs(rate.sigma.value / sigma - 1.0) <= 0.25 and rate.sigma.resolved, rate
        white = ax.white
        assert white.resolved, (white, ax.fit)
        assert abs(white.value - true_n) <= 4.0 * 0.5 * (white.hi - white.lo), white


def test_the_chi_square_of_white_noise_and_a_markov_rate_is_calibrated() -> None:
    # 40 records of white noise (1e-4 rad/sqrt(s)) and a Markov rate (1e-3 rad/s, T 20 s),
    # 1 h at 100 Hz: the chi-square of the true model against the octave estimates, with the
    # covariance the fit uses, has the median of chi-square on 18 degrees of freedom (17.3;
    # the median of 40 draws scatters by ~1.2, and the longest taus' few EDF skew it up, so
    # 13-23). The rate is a random walk over the 11 octaves below T, whose estimates stay
    # correlated beyond 6 octaves apart: taken there as a rate random walk in the share of
    # the Markov rate's Allan variance, the pairs' covariance made the median 54 (the true
    # model failing its test in most records), now summed over their lags as near pairs are.
    from pipeline.nav.noise_terms import _markov_model

    rng = np.random.default_rng(3)
    n, reps, n_white, sigma, corr_s = 360_000, 40, 1e-4, 1e-3, 20.0
    ys = []
    for _ in range(reps):
        inc = (n_white * np.sqrt(PERIOD_S) * rng.standard_normal(n)
               + _markov_angle(rng, n - 1, sigma, corr_s) * PERIOD_S)
        acc = AllanAccumulator(1, PERIOD_S, octave_max_m(n))
        acc.update(inc[:, None])
        ys.append(acc.result().avar[:, 0])
    r = acc.result()
    base = covariance_basis(r.taus_s, r.m, r.stride, n)
    basis = covariance_basis_markov(r.taus_s, r.m, r.stride, n, (("markov", corr_s),), base)
    model = _markov_model(r.taus_s, (("markov", corr_s),))
    c = np.zeros(model.a.shape[1])
    c[1], c[6] = n_white**2, sigma**2
    truth = model.a @ c
    cr = c[model.random]
    rel = np.einsum("abjk,j,k->ab", basis, cr, cr) / np.outer(truth, truth)
    w, v = np.linalg.eigh(rel)
    chi2 = [float(np.sum((v.T @ (y / truth - 1.0)) ** 2 / w)) for y in ys]
    assert len(truth) == 18 and w.min() > 0
    assert 13.0 <= float(np.median(chi2)) <= 23.0, np.median(chi2)
