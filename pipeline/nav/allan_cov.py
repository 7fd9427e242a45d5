"""Covariance of the overlapping Allan variance estimates at the octave taus, exact for a
Gaussian sum of the IEEE 952 random terms, to put in the fit's coefficient intervals.

With theta the angle at sample n (the running sum of the increments) and the second
difference d_m(n) = theta[n+2m] - 2 theta[n+m] + theta[n], the estimate at cluster size m is
AVAR_m = sum_{n in P_m} d_m(n)^2 / (2 tau_m^2 M_m) over its positions P_m = {0, s, .., (M-1) s}
(:mod:`pipeline.nav.allan`). For Gaussian noise Cov(d^2, d'^2) = 2 Cov(d, d')^2, so

    Cov(AVAR_a, AVAR_b) = sum_{n in P_a, n' in P_b} 2 C_ab(n' - n)^2 / (4 tau_a^2 tau_b^2 M_a M_b),
    C_ab(l) = Cov(d_a(0), d_b(l)) = sum_{p, q in 0..2} w_p w_q K(l + q m_b - p m_a),

w = (1, -2, 1), with K the generalized autocovariance of theta (valid for weights that cancel
constants and ramps, as second differences do). For the model AVAR = sum_j c_j g_j(tau) the
angle is a sum of independent parts, K = sum_j c_j kappa_j k_j, with per term (lag t in
samples):

- quantization: white angle error, k(t) = 1 at t = 0, else 0 (IEEE 952: variance Q^2);
- white rate (N): random-walk angle, k(t) = -|t| / 2;
- flicker rate (B): k(t) = t^2 ln|t| (Greenhall's generalized autocovariance, alpha = -1);
- rate random walk (K): k(t) = |t|^3 (alpha = -2);

and kappa_j fixed by Var(d_1) = 2 T^2 g_j(T) (the model at one sample). The rate ramp is
deterministic: it adds no variance. Hence Cov(AVAR_a, AVAR_b) = sum_jk c_j c_k B[a, b, j, k],
B from :func:`cov_basis` once per record (shared by its axes). The number of position pairs
at each lag is counted exactly (the record's ends included), so the diagonal equals
Greenhall's EDF where his continuous-time model matches the sampled angle
(``tests/nav/test_allan_cov.py``: the EDF 2 AVAR^2 / Var within 0.5 % for m >= 64; below it
ours counts the sampled white-rate random walk exactly and his differs by up to 15 % at
m = 1), and the covariance against a Monte Carlo.

What the covariance is: the octave estimates share samples, so they are correlated; for white
rate noise 0.53 between neighbouring octaves and 0.19 two octaves apart, for quantization 0.40
and 0.51, for rate random walk 0.89, 0.68, 0.49, 0.35 (one to four octaves), for flicker 0.69
and 0.31. Pairs more than ``BAND`` octaves apart keep only the quantization part (exact,
sparse) and the rate random walk part (summed over every ``h``-th lag, h = m_b / 256, its
cross-covariance being smooth there); the white and flicker correlations there are below 0.01.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Random terms (the first four of :data:`pipeline.nav.noise_terms.TERMS`).
N_RANDOM = 4
#: Octaves apart up to which every term's covariance is summed over every lag.
BAND = 6
#: Lags beyond the windows' overlap summed for the flicker term's tail (times m_b): its
#: cross-covariance falls as 1 / lag^2, so the squares left out are below 1e-3 of the sum.
FLICKER_MARGIN = 2


@numba.njit(cache=True)
def _kernel(t: float, term: int) -> float:
    at = abs(t)
    if term == 0:
        return 1.0 if at < 0.5 else 0.0
    if term == 1:
        return -0.5 * at
    if term == 2:
        return t * t * math.log(at) if at > 0 else 0.0
    return at * at * at


@numba.njit(cache=True)
def _cross(lag: float, ma: float, mb: float, term: int) -> float:
    s = 0.0
    for p in range(3):
        wp = -2.0 if p == 1 else 1.0
        for q in range(3):
            wq = -2.0 if q == 1 else 1.0
            s += wp * wq * _kernel(lag + mb * q - ma * p, term)
    return s


@numba.njit(cache=True)
def _pairs(lag: int, sa: int, na: int, sb: int, nb: int) -> int:
    """Position pairs n = sa i (0 <= i < na), n' = sb i' (0 <= i' < nb) with n' - n = lag
    (lag a multiple of sa, sb a multiple of sa)."""
    i_lo = max(0, -((-lag) // sb))
    i_hi = min(nb - 1, (lag + sa * (na - 1)) // sb)
    return max(0, i_hi - i_lo + 1)


@numba.njit(cache=True)
def _phi(ma: int, sa: int, na: int, mb: int, sb: int, nb: int, near: bool) -> np.ndarray:
    """Phi[j, k] = sum over position pairs of C^j(n' - n) C^k(n' - n) (unit kernels)."""
    out = np.zeros((N_RANDOM, N_RANDOM))
    c = np.empty(N_RANDOM)
    margin = FLICKER_MARGIN * mb if near else 0
    lo = -(2 * mb + margin)
    hi = 2 * ma + margin
    step = sa if near else sa * max(1, (mb // sa) // 256)
    first = -((-lo) // step) * step
    for lag in range(first, hi + 1, step):
        cnt = _pairs(lag, sa, na, sb, nb)
        if cnt == 0:
            continue
        if near:
            for j in range(N_RANDOM):
                c[j] = _cross(float(lag), float(ma), float(mb), j)
            for j in range(N_RANDOM):
                for k in range(N_RANDOM):
                    out[j, k] += cnt * c[j] * c[k]
        else:
            c3 = _cross(float(lag), float(ma), float(mb), 3)
            out[3, 3] += cnt * (step // sa) * c3 * c3
    if not near:  # the quantization part is non-zero only where two of the 9 points meet
        for p in range(3):
            for q in range(3):
                lag = p * ma - q * mb
                if lag % sa != 0:
                    continue
                cnt = _pairs(lag, sa, na, sb, nb)
                if cnt == 0:
                    continue
                c0 = _cross(float(lag), float(ma), float(mb), 0)
                c3 = _cross(float(lag), float(ma), float(mb), 3)
                out[0, 0] += cnt * c0 * c0
                out[0, 3] += cnt * c0 * c3
                out[3, 0] += cnt * c0 * c3
    return out


def cov_basis(m: np.ndarray, stride: np.ndarray, count: np.ndarray, period_s: float,
              g_one_sample: np.ndarray) -> np.ndarray:
    """(T, T, 4, 4) B with Cov(AVAR_a, AVAR_b) = sum_jk c_j c_k B[a, b, j, k] (module
    docstring) for cluster sizes m, strides and position counts (T,) at period T [s];
    g_one_sample (4,): the model's columns g_j at tau = T (quantization, white, flicker, RRW)."""
    n_tau = len(m)
    kappa = np.array([2.0 * period_s**2 * g_one_sample[j] / _cross(0.0, 1.0, 1.0, j)
                      for j in range(N_RANDOM)])
    kk = np.outer(kappa, kappa)
    taus = np.asarray(m, float) * period_s
    out = np.zeros((n_tau, n_tau, N_RANDOM, N_RANDOM))
    for a in range(n_tau):
        for b in range(a, n_tau):
            phi = _phi(int(m[a]), int(stride[a]), int(count[a]), int(m[b]), int(stride[b]),
                       int(count[b]), b - a <= BAND)
            v = 2.0 * phi * kk / (4.0 * taus[a] ** 2 * taus[b] ** 2 * count[a] * count[b])
            out[a, b] = v
            out[b, a] = v.T
    return out
