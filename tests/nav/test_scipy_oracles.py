"""Our own linear algebra against scipy's (scipy as the independent implementation)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from pipeline.nav.estimators import LoopErrorModel, _expm_taylor


@pytest.mark.parametrize("norm", [1e-6, 0.3, 0.5, 2.0, 40.0])
def test_expm_taylor_equals_scipy_expm(norm):
    """Scaling to norm <= 0.5 and 12 Taylor terms leave a truncation of ~0.5^13 / 13! ~ 2e-14;
    s squarings amplify rounding by up to 2^s (s = 7 at norm 40): 1e-11 of the largest entry
    is a bound that a wrong term or a missing squaring exceeds by orders of magnitude."""
    rng = np.random.default_rng(int(norm * 1e6) % 2**32)
    a = rng.normal(size=(16, 16))
    a *= norm / np.abs(a).sum(axis=-1).max()
    want = expm(a)
    np.testing.assert_allclose(_expm_taylor(a), want, rtol=0, atol=1e-11 * np.abs(want).max())


def test_expm_taylor_of_a_stack_and_of_a_rotation():
    rng = np.random.default_rng(3)
    stack = rng.normal(size=(4, 8, 8)) * 0.2
    np.testing.assert_allclose(_expm_taylor(stack), np.stack([expm(m) for m in stack]),
                               rtol=0, atol=1e-13)
    # exp of a skew matrix is a rotation: orthonormal, about the axis by |w|
    w = np.array([0.3, -1.2, 0.7])
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    r = _expm_taylor(k)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(r, expm(k), atol=1e-14)


def test_loop_error_model_transition_is_scipys():
    """The model's one-step transition A = exp(F dt) (Van Loan block) against scipy's."""
    model = LoopErrorModel((0.05, 1e-6, 0.02), lat_rad=math.radians(55.75), height_m=150.0,
                           c_ref=np.eye(3), arw_radpss=np.full(3, 1e-6),
                           vrw_mpss=np.full(3, 1e-4))
    want = expm(model.f * model.step_s)
    np.testing.assert_allclose(model.a, want, rtol=0, atol=1e-12 * np.abs(want).max())


def test_chi2_ppf_is_scipy_stats_chi2_ppf_bit_for_bit():
    """noise_terms.chi2_ppf evaluates the formula scipy.stats.chi2.ppf does, so the intervals
    of every noise term are unchanged by not importing scipy.stats."""
    from scipy.stats import chi2

    from pipeline.nav.noise_terms import TAIL_HI, TAIL_LO, chi2_ppf

    df = np.concatenate([np.geomspace(1e-3, 1e4, 60), [0.5, 1.0, 2.0, 8.0, 37.5]])
    for q in (TAIL_LO, TAIL_HI, 0.5):
        np.testing.assert_array_equal(chi2_ppf(q, df), chi2.ppf(q, df))


def test_lagged_cross_is_the_sum_over_scipy_lfilter():
    """coloured._lagged_cross: sum_m g_m h_m with h the first-order filter of g, against
    scipy.signal.lfilter([0, phi], [1, -phi]); rounding only (1e-12 relative of sums of
    up to 5000 terms of one sign pattern)."""
    from scipy.signal import lfilter

    from pipeline.nav.coloured import _lagged_cross

    g = np.random.default_rng(5).normal(size=(5000, 12))
    for phi in (0.0, 0.3, 0.99, 0.99999):
        h = lfilter([0.0, phi], [1.0, -phi], g, axis=0)
        want = np.sum(g * h, axis=0)
        np.testing.assert_allclose(_lagged_cross(g, phi), want, rtol=1e-12,
                                   atol=1e-12 * np.abs(g * h).sum(axis=0).max())


def test_nnls_equals_scipy_nnls_on_random_and_noise_fit_problems():
    """pipeline.nav.nnls against scipy.optimize.nnls (the same Lawson-Hanson active set):
    the unique minimiser of a full-rank problem, so the same x to rounding (1e-10 of |x|, the
    conditioning of these column-scaled problems is below 1e4), including problems whose
    solution has active bounds, and the weighted IEEE 952 design the noise fit solves."""
    from scipy.optimize import nnls as scipy_nnls

    from pipeline.nav.nnls import nnls
    from pipeline.nav.noise_terms import design

    rng = np.random.default_rng(11)
    problems = []
    for m, n in ((3, 2), (12, 5), (30, 5), (8, 8), (40, 3)):
        for _ in range(40):
            a = rng.normal(size=(m, n))
            problems.append((a, a @ rng.normal(size=n) + 0.3 * rng.normal(size=m)))
    taus = 0.01 * 2.0 ** np.arange(18)
    g = design(taus)
    for c_true in ([1e-12, 1e-10, 0, 0, 0], [0, 1e-10, 1e-13, 1e-17, 0],
                   [1e-13, 4e-11, 2e-14, 0, 1e-22]):
        y = g @ np.asarray(c_true) * np.exp(0.1 * rng.normal(size=len(taus)))
        w = 1.0 / y
        aw = g * w[:, None]
        scale = np.linalg.norm(aw, axis=0)
        problems.append((aw / scale, y * w))
    active = 0
    for a, b in problems:
        x, r = nnls(a, b)
        want, r_want = scipy_nnls(a, b)
        active += int(np.any(want == 0))
        np.testing.assert_allclose(x, want, rtol=0, atol=1e-10 * max(1.0, np.abs(want).max()))
        assert r == pytest.approx(r_want, rel=1e-10, abs=1e-14)
    assert active > 50  # the bounds bind in many of them: the active set is exercised


def test_nnls_solves_every_short_weighted_noise_design():
    """The noise fit's problems over few taus (a fit's tail, a short record): 1300 weighted
    IEEE 952 designs of 4-9 octaves with random coefficients spanning 4 decades and 30 %
    scatter, each solved (no step limit reached) and equal to scipy's. Here a step that
    brought a coefficient to its bound left it at rounding (2e-16) instead of 0, and the loop
    repeated that step until the limit: 1 of these 1300 problems (2 of 12,000) and 2 of 100
    long simulated records (200,000 s at 1 Hz, one accelerometer axis each) raised "nnls: no
    solution in 200 steps"; the problems are drawn once from a fixed seed."""
    from scipy.optimize import nnls as scipy_nnls

    from pipeline.nav.nnls import nnls
    from pipeline.nav.noise_terms import design

    rng = np.random.default_rng(0)
    for _ in range(1300):
        k = int(rng.integers(4, 10))
        taus = 2.0 ** (np.arange(k) + rng.integers(0, 12))
        g = design(taus)
        c = (np.abs(rng.normal(size=5)) * 10.0 ** rng.uniform(-2, 2, size=5)
             * np.array([1.0, 1.0, 1.0, 1e-4, 1e-8]))
        y = g @ c * np.exp(0.3 * rng.normal(size=k))
        aw = g / y[:, None]  # weights 1 / AVAR, as the fit's first pass
        aw /= np.linalg.norm(aw, axis=0)
        x, _ = nnls(aw, np.ones(k), maxiter=200)
        want, _ = scipy_nnls(aw, np.ones(k))
        np.testing.assert_allclose(x, want, rtol=0, atol=1e-9 * max(1.0, np.abs(want).max()))
