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
B from :func:`cov_basis` once per record (shared by its axes).

IEEE 952 Annex C's correlated terms, when a fit takes them (:mod:`pipeline.nav.markov_terms`),
come in through :func:`cov_basis_markov` with two more kernels for correlation times Tn
[samples] (the basis then depends on Tn, so it is made per axis, for the fitted times):

- bounded (first-order Markov) angle: k(t) = e^{-|t|/Tn} - 1;
- first-order Markov rate: k(t) = -(Tn |t| + Tn^2 e^{-|t|/Tn}), summed as
  -Tn^2 (e^{-a} - 1 + a - a^2 / 2), a = |t| / Tn (the constant and t^2 / 2 added cancel in
  the double second difference, and so does the loss of digits of the first form for Tn >> t).

Their second differences' cross-covariance is not confined to the windows' overlap: it falls as
e^{-lag/Tn} beyond it, summed to ``MARKOV_TAIL`` Tn. Pairs more than ``BAND`` octaves apart sum
the rate random walk and Markov block over every h-th lag (:func:`_phi_far`: a Markov rate is
a random walk over the octaves below its T, whose estimates stay correlated that far apart),
or, where that would take too many lags, take the terms as the power laws they follow there
(:func:`cov_basis_markov`). The number of position pairs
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

from pipeline.nav.markov_terms import markov_column

#: Random terms (the first four of :data:`pipeline.nav.noise_terms.TERMS`).
N_RANDOM = 4
#: Octaves apart up to which every term's covariance is summed over every lag.
BAND = 6
#: Lags beyond the windows' overlap summed for the flicker term's tail (times m_b): its
#: cross-covariance falls as 1 / lag^2, so the squares left out are below 1e-3 of the sum.
FLICKER_MARGIN = 2


#: Terms of :func:`cov_basis_markov`: the four random IEEE terms, then the bounded angle and the
#: Markov rate.
N_MARKOV_BASIS = 6
#: Correlation times beyond the windows' overlap summed for the Markov terms: e^{-24} of the
#: product left out.
MARKOV_TAIL = 12.0
#: Lags at most summed for a pair of taus more than ``BAND`` octaves apart (:func:`_phi_far`).
FAR_LAGS = 1 << 16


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


@numba.njit(cache=True)
def _kernel_markov(t: float, term: int, tn: float) -> float:
    """Unit kernels of the Markov terms (module docstring): 4 bounded angle, 5 Markov rate."""
    a = abs(t) / tn
    if term == 4:
        return math.expm1(-a)
    if a < 0.05:  # e^{-a} - 1 + a - a^2 / 2 by its series (terms to a^8: rounding-exact)
        phi = 0.0
        term_k = a * a * a / 6.0
        for k in range(3, 9):
            phi += -term_k if k % 2 == 1 else term_k
            term_k *= a / (k + 1)
    else:
        phi = math.expm1(-a) + a - 0.5 * a * a
    return -tn * tn * phi


@numba.njit(cache=True)
def _cross_any(lag: float, ma: float, mb: float, term: int, tn_angle: float,
               tn_rate: float) -> float:
    s = 0.0
    for p in range(3):
        wp = -2.0 if p == 1 else 1.0
        for q in range(3):
            wq = -2.0 if q == 1 else 1.0
            t = lag + mb * q - ma * p
            if term < 4:
                k = _kernel(t, term)
            else:
                k = _kernel_markov(t, term, tn_angle if term == 4 else tn_rate)
            s += wp * wq * k
    return s


@numba.njit(cache=True)
def _add_lags(out: np.ndarray, first: int, last: int, step: int, sa: int, na: int, sb: int,
              nb: int, ma: int, mb: int, terms: np.ndarray, tn_angle: float,
              tn_rate: float) -> None:
    """Add sum over lags first, first + step, .. <= last (``first`` rounded up to a multiple
    of sa) of pairs x C^j C^k (x step / sa: each lag stands for the step / sa lags around it)
    for the ``terms`` listed."""
    c = np.zeros(N_MARKOV_BASIS)
    start = -((-first) // sa) * sa
    for lag in range(start, last + 1, step):
        cnt = _pairs(lag, sa, na, sb, nb)
        if cnt == 0:
            continue
        for j in terms:
            c[j] = _cross_any(float(lag), float(ma), float(mb), j, tn_angle, tn_rate)
        w = cnt * (step // sa)
        for j in terms:
            for k in terms:
                out[j, k] += w * c[j] * c[k]


@numba.njit(cache=True)
def _phi_markov(ma: int, sa: int, na: int, mb: int, sb: int, nb: int, tn_angle: float,
                tn_rate: float) -> np.ndarray:
    """Phi[j, k] of :func:`_phi` for the six terms of :func:`cov_basis_markov`, a pair of taus
    at most ``BAND`` octaves apart: every lag within the windows' overlap, and beyond it the
    Markov (and flicker) tails every h-th lag (the other kernels' cross-covariance is 0
    there), h = 1/16 of the shorter correlation time, to ``MARKOV_TAIL`` of the longer."""
    out = np.zeros((N_MARKOV_BASIS, N_MARKOV_BASIS))
    reach = int(MARKOV_TAIL * max(tn_angle, tn_rate)) + 1
    lo_all = max(-(2 * mb + reach), -sa * (na - 1))  # no position pairs beyond these
    hi_all = min(2 * ma + reach, sb * (nb - 1))
    tail_step = sa * max(1, int(min(tn_angle, tn_rate) / 16.0) // sa)
    _add_lags(out, -2 * mb, 2 * ma, sa, sa, na, sb, nb, ma, mb, np.arange(N_MARKOV_BASIS),
              tn_angle, tn_rate)
    tails = np.array([2, 4, 5])
    half = (tail_step // 2 // sa) * sa  # each tail lag the middle of the step / sa it stands for
    _add_lags(out, 2 * ma + sa + half, hi_all, tail_step, sa, na, sb, nb, ma, mb, tails,
              tn_angle, tn_rate)
    # the left tail, walked from the window outwards: lags -2 mb - sa - half, .. >= lo_all
    n_left = (-2 * mb - sa - half - lo_all) // tail_step
    if n_left >= 0:
        _add_lags(out, -2 * mb - sa - half - n_left * tail_step, -2 * mb - sa - half,
                  tail_step, sa, na, sb, nb, ma, mb, tails, tn_angle, tn_rate)
    return out


def _phi_far(ma: int, sa: int, na: int, mb: int, sb: int, nb: int, tn_angle: float,
             tn_rate: float) -> np.ndarray | None:
    """Phi[j, k] of :func:`_phi_markov` for the rate random walk and the Markov terms of a pair
    of taus more than ``BAND`` octaves apart, summed over every h-th lag of the windows and the
    tails, h = 1/256 of the longer window or 1/16 of the shorter correlation time if less
    (their cross-covariances are smooth on those scales there); None when that takes more
    than ``FAR_LAGS`` lags (a correlation time of a few samples against a long window, where
    the terms follow their power laws and :func:`cov_basis_markov` takes them so)."""
    reach = int(MARKOV_TAIL * max(tn_angle, tn_rate)) + 1
    lo = max(-(2 * mb + reach), -sa * (na - 1))
    hi = min(2 * ma + reach, sb * (nb - 1))
    step = sa * max(1, int(min(mb / 256.0, min(tn_angle, tn_rate) / 16.0)) // sa)
    if (hi - lo) // step > FAR_LAGS:
        return None
    out = np.zeros((N_MARKOV_BASIS, N_MARKOV_BASIS))
    _add_lags(out, lo, hi, step, sa, na, sb, nb, ma, mb, np.array([3, 4, 5]), tn_angle,
              tn_rate)
    return out


def _far_shares(base_ab: np.ndarray, share_angle: float, share_rate: float) -> np.ndarray:
    """(6, 6) B of a pair of taus more than ``BAND`` octaves apart with the Markov terms taken
    as the power laws they follow there (:func:`cov_basis_markov`): the bounded angle as white
    angle in ``share_angle`` (the root of the product of the pair's shares), the Markov rate
    as a rate random walk in ``share_rate`` (times K^2 per unit variance); ``base_ab`` (4, 4):
    the pair's block of the record's :func:`cov_basis`."""
    v = np.zeros((N_MARKOV_BASIS, N_MARKOV_BASIS))
    sa, sr = share_angle, share_rate
    v[4, 4] = sa * sa * base_ab[0, 0]
    v[0, 4] = v[4, 0] = sa * base_ab[0, 0]
    v[3, 4] = v[4, 3] = sa * base_ab[0, 3]
    v[5, 5] = sr * sr * base_ab[3, 3]
    v[3, 5] = v[5, 3] = sr * base_ab[3, 3]
    v[0, 5] = v[5, 0] = sr * base_ab[0, 3]
    v[4, 5] = v[5, 4] = sa * sr * base_ab[0, 3]
    return v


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


def cov_basis_markov(m: np.ndarray, stride: np.ndarray, count: np.ndarray, period_s: float,
                     g_one_sample: np.ndarray, tau_angle_s: float, tau_rate_s: float,
                     base: np.ndarray) -> np.ndarray:
    """(T, T, 6, 6) B as :func:`cov_basis` for the four random IEEE terms, the bounded angle
    and the Markov rate of correlation times ``tau_angle_s``, ``tau_rate_s`` [s] (module
    docstring); g_one_sample (6,): the model's columns at tau = T in that order; ``base``: the
    record's :func:`cov_basis`, whose 4 x 4 part this keeps.

    Pairs more than ``BAND`` octaves apart: the block of the rate random walk and the Markov
    terms from :func:`_phi_far` where it sums them; their cross terms with quantization (and
    the block where :func:`_phi_far` does not sum it) from the power laws the Markov terms
    follow there (their near-pair cross-covariances are exact): the bounded angle as white
    angle (quantization of Q^2 = s^2) in the share rho(tau) = AVAR_angle / (3 s^2 / tau^2)
    of its Allan variance, the Markov rate as a rate random walk of K^2 = 2 sigma^2 / T in
    the share AVAR_rate / (K^2 tau / 3); their white-rate parts, like the white and flicker
    terms', are not correlated that far apart."""
    n_tau = len(m)
    tn_angle = max(float(tau_angle_s) / period_s, 1e-3)
    tn_rate = max(float(tau_rate_s) / period_s, 1e-3)
    unit = np.array([_cross_any(0.0, 1.0, 1.0, j, tn_angle, tn_rate)
                     for j in range(N_MARKOV_BASIS)])
    kappa = 2.0 * period_s**2 * np.asarray(g_one_sample, float) / unit
    kk = np.outer(kappa, kappa)
    taus = np.asarray(m, float) * period_s
    out = np.zeros((n_tau, n_tau, N_MARKOV_BASIS, N_MARKOV_BASIS))
    # each term's share of the power law it follows at long and short taus respectively
    rho_angle = markov_column("angle_markov", taus, tau_angle_s) * taus**2 / 3.0
    k2_per_var = 2.0 / float(tau_rate_s)
    rho_rate = markov_column("markov", taus, tau_rate_s) / (k2_per_var * taus / 3.0)
    for a in range(n_tau):
        for b in range(a, n_tau):
            scale = kk / (2.0 * taus[a] ** 2 * taus[b] ** 2 * count[a] * count[b])
            pair = (int(m[a]), int(stride[a]), int(count[a]), int(m[b]), int(stride[b]),
                    int(count[b]), tn_angle, tn_rate)
            if b - a <= BAND:
                v = _phi_markov(*pair) * scale
            else:
                v = _far_shares(base[a, b], math.sqrt(rho_angle[a] * rho_angle[b]),
                                math.sqrt(rho_rate[a] * rho_rate[b]) * k2_per_var)
                far = _phi_far(*pair)
                if far is not None:
                    v[3:, 3:] = far[3:, 3:] * scale[3:, 3:]
            out[a, b] = v
            out[b, a] = v.T
    out[:, :, :N_RANDOM, :N_RANDOM] = base  # the random terms' block, of every tau pair
    return out
