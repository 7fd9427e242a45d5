"""The Allan variance of several still spans combined (pipeline/nav/allan_spans.py) against
direct sums, a Monte Carlo of its spread and a record whose poses differ.

Spans are white noise drawn here (rate noise of N [rad/sqrt(s)] at period T: per-sample angle
increments of standard deviation N sqrt(T)), whose Allan variance is N^2 / tau exactly."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.nav.allan import allan_variance
from pipeline.nav.allan_spans import LabelledAllan, analysis_of_spans, combine_allan
from pipeline.nav.noise import analysis_from_allan

PERIOD_S = 0.01
ARW_RADPSS = 5.8e-6  # 0.02 deg/sqrt(h)
VRW_MPSS = 8.3e-4  # 0.05 m/s/sqrt(h)


def _white(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    return (rng.normal(0.0, ARW_RADPSS * PERIOD_S**0.5, (n, 3)),
            rng.normal(0.0, VRW_MPSS * PERIOD_S**0.5, (n, 3)))


def test_one_span_is_the_record_analysed_alone() -> None:
    # a record of one span: the same Allan variance, EDF and covariance as the record's own
    # analysis, so the same fit to the last bit
    dth, dv = _white(np.random.default_rng(1), 20_000)
    allan = allan_variance(dth, dv, period_s=PERIOD_S)
    ours, ref = analysis_of_spans([allan]), analysis_from_allan(allan)
    for a, b in zip(ours.gyro + ours.accel, ref.gyro + ref.accel, strict=True):
        assert np.array_equal(a.coefficients, b.coefficients)
        assert a.white == b.white and np.array_equal(a.avar_hi, b.avar_hi)


def test_the_combination_is_the_mean_square_difference_over_every_span() -> None:
    # AVAR(tau) = sum over every position of every span of d^2 / (2 tau^2 M): the spans'
    # second differences summed here directly with numpy (fully overlapping, stride 1), to
    # float rounding (1e-10); taus only the longest span has are its own
    rng = np.random.default_rng(2)
    spans = [_white(rng, n) for n in (3000, 1100, 700, 260)]
    parts = [allan_variance(dth, dv, period_s=PERIOD_S, overlap=None) for dth, dv in spans]
    comb = combine_allan(parts).allan
    for t, m in enumerate(comb.m):
        total, count = np.zeros(6), 0
        for dth, dv in spans:
            x = np.hstack([dth, dv])
            theta = np.vstack([np.zeros((1, 6)), np.cumsum(x, axis=0)])
            if len(x) < 2 * m:
                continue
            d = theta[2 * m:] - 2.0 * theta[m:-m] + theta[: -2 * m]
            total += (d * d).sum(axis=0)
            count += len(d)
        tau = m * PERIOD_S
        assert comb.count[t] == count
        assert np.allclose(comb.avar[t], total / (2.0 * tau**2 * count), rtol=1e-10)
    assert comb.taus_s[-1] == parts[0].taus_s[-1] and comb.n_samples == 5060


def test_the_spread_of_the_combination_is_its_stated_covariance() -> None:
    # 4000 draws of four spans of unequal length of white rate noise (N = 1, T = 1): the
    # sample variance of the combined estimate at the first four taus against the diagonal of
    # the combined covariance (each span's exact covariance, weighted by its share of the
    # terms squared), within 8 % (the sample variance of 4000 near-Gaussian values scatters by
    # sqrt(2 / 4000) = 2.2 %: 3.6 sd), and the correlation of neighbouring taus within 0.06
    # (its own scatter about 1 / sqrt(4000) = 0.016)
    rng = np.random.default_rng(3)
    lengths = (2000, 900, 500, 300)
    # the draws as 4000 columns of each span (every column its own record)
    parts = [allan_variance(rng.normal(0.0, 1.0, (n, 4000)), period_s=1.0) for n in lengths]
    draws = (sum(p.count[:4, None] * p.avar[:4] for p in parts)
             / sum(p.count[:4, None] for p in parts)).T
    comb = combine_allan([dataclasses.replace(p, avar=p.avar[:, :1]) for p in parts])
    white = np.array([0.0, 1.0, 0.0, 0.0])  # the basis's coefficients: N^2 = 1 alone
    cov = np.einsum("abjk,j,k->ab", comb.cov_by_term[:4, :4], white, white)
    measured = np.cov(draws, rowvar=False)
    assert np.diag(measured) == pytest.approx(np.diag(cov), rel=0.08)
    corr = measured / np.sqrt(np.outer(np.diag(measured), np.diag(measured)))
    stated = cov / np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    assert np.abs(np.diag(corr, 1) - np.diag(stated, 1)).max() < 0.06
    # the EDF follows the same weights: with equal shares it is the spans' EDF summed
    half = combine_allan([allan_variance(rng.normal(0.0, 1.0, (1000, 1)), period_s=1.0)
                          for _ in range(2)])
    one = combine_allan([allan_variance(rng.normal(0.0, 1.0, (1000, 1)), period_s=1.0)])
    assert half.edf_by_alpha[0] == pytest.approx(2.0 * one.edf_by_alpha[0], rel=1e-12)


def test_a_step_between_poses_does_not_enter_the_combination() -> None:
    # 12 poses of 30 s whose constant rates differ by up to 20 deg/h (the Earth rate's
    # projection and the bias change with the pose): joined, the steps dominate the long taus
    # (a rate random walk or ramp several times the white level at 10 s); analysed span by
    # span and combined, the white noise alone, N within 3 of its 68 % half-widths of the
    # truth and nothing else resolved on the gyros
    rng = np.random.default_rng(4)
    acc = LabelledAllan(PERIOD_S, 3000, np.arange(12))  # a label per pose of 3000 samples
    joined_dth, joined_dv = [], []
    for i in range(12):
        dth, dv = _white(rng, 3000)
        dth = dth + rng.uniform(-1e-4, 1e-4, 3) * PERIOD_S
        acc.update(3000 * i, dth, dv)
        joined_dth.append(dth)
        joined_dv.append(dv)
    combined = acc.result()
    joined = analysis_from_allan(allan_variance(np.vstack(joined_dth), np.vstack(joined_dv),
                                                period_s=PERIOD_S))
    at_10s = int(np.argmin(np.abs(combined.allan.taus_s - 10.24)))
    for axis in range(3):
        ax = combined.gyro[axis]
        half = (ax.white.hi - ax.white.lo) / 2.0
        assert ax.white.resolved and abs(ax.white.value - ARW_RADPSS) < 3.0 * half
        assert not any(ax.term(t).resolved for t in ("bias_instability", "rate_random_walk",
                                                     "rate_ramp"))
        white_10s = ARW_RADPSS**2 / combined.allan.taus_s[at_10s]
        assert joined.allan.avar[at_10s, axis] > 4.0 * white_10s
        assert combined.allan.avar[at_10s, axis] < 2.0 * white_10s
