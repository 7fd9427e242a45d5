"""The largest coloured noise the still positions of a record allow, from their own Allan variance.

The multi-position fit's 1 sigma counts the coloured noise (bias instability B as flicker, rate
random walk K) that its residual shows across positions (:mod:`pipeline.nav.variance_components`,
REML). With few positions the residual cannot tell a wandering bias from what the model lacks,
and REML can read model error as a coloured term far larger than the sensor's (a hand-turned
session: docs/method.md §8 gives the figures). A term of the rate is in every window's noise, so
the Allan variance inside the still positions bounds it:

    AVAR(tau) >= B^2 f(tau) and >= K^2 tau / 3,

f(tau) the Allan variance of the flicker of B = 1 (the same Gauss-Markov sum the covariance
uses, :func:`pipeline.nav.coloured.window_mean_shapes`, two adjacent windows of tau). The
positions' estimates are combined per tau (:func:`pipeline.nav.allan_spans.combine_allan`,
never across a rotation), taken at their upper 97.5 % chi-square bound with the smallest
equivalent degrees of freedom of the noise types, and the bound of each term and axis is the
smallest over the taus. A term REML finds below its bound is kept as found.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.core.errors import PipelineError
from pipeline.nav.allan import allan_variance
from pipeline.nav.allan_spans import combine_allan
from pipeline.nav.coloured import window_mean_shapes
from pipeline.nav.noise_terms import chi2_ppf

#: Probability that the Allan estimate at a tau lies below the bound taken from it.
BOUND_LEVEL = 0.975


@dataclass(frozen=True)
class TermBounds:
    """(3,) per body axis the largest bias instability [rad/s], [m/s^2] and rate random walk
    [rad/s/sqrt(s)], [m/s^2/sqrt(s)] of the gyros and the accelerometers the positions allow
    (infinite where no position is long enough for a tau)."""

    gyro_bi_radps: np.ndarray
    gyro_rrw_radps_sqrts: np.ndarray
    accel_bi_mps2: np.ndarray
    accel_rrw_mps2_sqrts: np.ndarray


def _flicker_allan(taus_s: np.ndarray, tau_min_s: float, tau_max_s: float) -> np.ndarray:
    """(T,) the Allan variance of the flicker of B = 1 at each tau: half the mean square
    difference of two adjacent tau-windows' means (the random walk's is tau / 3 in closed
    form)."""
    flicker = np.zeros(len(taus_s))
    for i, tau in enumerate(taus_s):
        f, _ = window_mean_shapes(np.array([tau, 2.0 * tau]), np.array([2.0 * tau, 3.0 * tau]),
                                  tau_min_s, tau_max_s)
        flicker[i] = 0.5 * (f[0, 0] + f[1, 1] - 2.0 * f[0, 1])
    return flicker


def position_bounds(dtheta_rad: np.ndarray, dv_mps: np.ndarray, period_s: float,
                    spans: Sequence[tuple[int, int]], tau_min_s: float, tau_max_s: float
                    ) -> TermBounds:
    """The bounds of the coloured terms from the still positions (module docstring).

    Args:
        dtheta_rad, dv_mps: (N, 3) raw body increments [rad], [m/s] of the record.
        period_s: sample period [s].
        spans: each still position's samples [first, end).
        tau_min_s, tau_max_s: the flicker's correlation times, as the fit's covariance takes
            them.

    Returns:
        TermBounds; infinite bounds when no position holds a tau.
    """
    parts = [allan_variance(dtheta_rad[a:b], dv_mps[a:b], period_s=period_s)
             for a, b in spans if b - a >= 2]
    try:
        comb = combine_allan(parts)
    except PipelineError:  # no position long enough for one tau: nothing bounds the terms
        inf = np.full(3, np.inf)
        return TermBounds(inf, inf, inf, inf)
    allan = comb.allan
    edf = np.minimum.reduce(list(comb.edf_by_alpha.values()))
    upper = allan.avar * (edf / chi2_ppf(1.0 - BOUND_LEVEL, edf))[:, None]  # (T, 6)
    flicker = _flicker_allan(allan.taus_s, tau_min_s, tau_max_s)
    walk = allan.taus_s / 3.0  # the random walk of K = 1: AVAR = tau / 3

    def bound(shape: np.ndarray) -> np.ndarray:
        ok = shape > 0.0
        if not ok.any():
            return np.full(6, np.inf)
        return np.sqrt(np.min(upper[ok] / shape[ok, None], axis=0))

    b, k = bound(flicker), bound(walk)
    return TermBounds(b[:3], k[:3], b[3:], k[3:])
