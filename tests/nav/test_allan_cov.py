"""The covariance of the octave Allan variance estimates (pipeline.nav.allan_cov) against
Greenhall's EDF (its diagonal) and a Monte Carlo (its correlations)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.nav.allan import AllanAccumulator, edf_oadev, octave_max_m
from pipeline.nav.noise_terms import covariance_basis, design


def _taus(n: int, period_s: float = 1.0):
    acc = AllanAccumulator(1, period_s, octave_max_m(n))
    acc.update(np.zeros((n, 1)))
    return acc.result()


@pytest.mark.parametrize(("term", "alpha"), [(0, 2), (1, 0), (2, -1), (3, -2)])
def test_diagonal_is_greenhalls_edf(term: int, alpha: int) -> None:
    # Greenhall's EDF is exact for the overlapping estimator of one power-law noise where his
    # continuous-time model with its sampling filter (f = m) matches the sampled angle, m >=
    # 64 (below it ours counts the sampled white-rate random walk exactly and differs from
    # his by up to 15 % at m = 1, 5 % at m = 16); the longest tau (one position) takes
    # another formula in his paper, so it is left out.
    n = 200_000
    r = _taus(n)
    basis = covariance_basis(r.taus_s, r.m, r.stride, n)
    i = np.arange(len(r.m))
    ours = 2.0 * design(r.taus_s)[:, term] ** 2 / basis[i, i, term, term]
    ref = edf_oadev(alpha, r.m, r.stride, n)
    keep = (r.m >= 64) & (i < len(i) - 1)
    np.testing.assert_allclose(ours[keep], ref[keep], rtol=0.005)


@pytest.mark.parametrize("kind", ["quantization+white", "rate random walk"])
def test_covariance_against_a_monte_carlo(kind: str) -> None:
    # 300 records of 8192 samples: the sampling error of a correlation is (1 - rho^2) /
    # sqrt(300) <= 0.06 and of a standard deviation ~5 % (kurtosis of a chi-square with
    # thousands of degrees of freedom ~ Gaussian), so 0.15 and 15 % are 2.5-3 sigma.
    n, reps = 8192, 300
    rng = np.random.default_rng(7)
    ys = []
    for _ in range(reps):
        if kind == "rate random walk":
            x = np.cumsum(rng.standard_normal(n))
            c = np.array([0.0, 0.0, 0.0, 1.0])
        else:  # white angle error of variance 1 (Q = 1) plus white rate (N = 1)
            x = np.diff(rng.standard_normal(n + 1)) + rng.standard_normal(n)
            c = np.array([1.0, 1.0, 0.0, 0.0])
        acc = AllanAccumulator(1, 1.0, octave_max_m(n))
        acc.update(x[:, None])
        ys.append(acc.result().avar[:, 0])
    r = acc.result()
    emp = np.cov(np.array(ys).T)
    pred = np.einsum("abjk,j,k->ab", covariance_basis(r.taus_s, r.m, r.stride, n), c, c)
    keep = slice(1, 10)  # m = 2 .. 512: several positions, the discrete random walk's m >= 2
    sd_e, sd_p = np.sqrt(np.diag(emp))[keep], np.sqrt(np.diag(pred))[keep]
    np.testing.assert_allclose(sd_e, sd_p, rtol=0.15)
    corr_e = (emp / np.outer(np.sqrt(np.diag(emp)), np.sqrt(np.diag(emp))))[keep, keep]
    corr_p = (pred / np.outer(np.sqrt(np.diag(pred)), np.sqrt(np.diag(pred))))[keep, keep]
    for lag in (1, 2):
        np.testing.assert_allclose(np.diag(corr_e, lag), np.diag(corr_p, lag), atol=0.15)
