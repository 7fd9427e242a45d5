"""What a bias estimate's 1 sigma owes to more than white noise: coloured terms and floors.

Body axes X right, Y forward, Z up; rad/s inside, deg/h in :class:`SigmaBudget`.

Coloured gyro noise (the record's own IEEE 952 terms, :mod:`pipeline.nav.noise_terms`): bias
instability B as flicker (a sum of first-order Gauss-Markov processes, one-sided PSD
B^2 / (pi f), the same construction the simulator uses) and rate random walk K. An estimate
is scored against the true bias *averaged over its own window*; a plain mean over the window
(the direct estimate) meets that by construction, but the loop and the free-inertial fit
weight the window unevenly, so a wandering bias leaves an error. The error is a linear
functional of the coloured rate on the estimator's 1-s grid, through the same linear error
model (:class:`pipeline.nav.estimators.LoopErrorModel`) and the same fit as the white noise,
minus the window mean: its gains come from one adjoint pass (:func:`adjoint_gains`) and its
variance exactly from the processes' covariances (:func:`coloured_sigma`), O(K) each. (The
first form pushed 200 realisations per term through the model: most of the estimators' time,
with 5 % Monte Carlo scatter; tests/nav/test_coloured.py checks the exact variances against
such realisations.)

Systematic floors of a single-position test (ENU Earth rate w = (0, W cos L, W sin L)): an
attitude error Phi of the reference moves the Earth rate the estimate subtracts by
C^T (Phi x w). Heading error Phi_U: W cos L Phi_U on the east-pointing axis (0.22 deg/h per
degree at 34 deg latitude); levelling error from accelerometer biases, Phi_E = b_N / g,
Phi_N = -b_E / g: W sin L Phi_N east, W sin L Phi_E north, W cos L Phi_E up.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numba
import numpy as np

from pipeline.core.units import DPH_PER_RADPS
from pipeline.nav.earth import earth_rate_enu
from pipeline.nav.rotations import skew

#: Ratio of neighbouring correlation times in a flicker sum (ripple of its PSD < 1 dB).
FLICKER_RATIO = 3.0
#: Names of the 1 sigma contributions, in report order.
SIGMA_TERMS = ("white", "bias_instability", "rate_random_walk", "heading_reference",
               "levelling")


@numba.njit(cache=True)
def _gauss_markov_sum(w: np.ndarray, phi: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """sum_i x_i with x_i[k] = phi_i x_i[k-1] + gain_i w[k, i, :], x_i[0] stationary."""
    n, n_pole, k = w.shape[0], w.shape[1], w.shape[2]
    out = np.zeros((n, k))
    for i in range(n_pole):
        sd = gain[i] / math.sqrt(max(1.0 - phi[i] * phi[i], 1e-300))
        for j in range(k):
            x = sd * w[0, i, j]
            out[0, j] += x
            for t in range(1, n):
                x = phi[i] * x + gain[i] * w[t, i, j]
                out[t, j] += x
    return out


def flicker_poles(period_s: float, tau_min_s: float, tau_max_s: float,
                  ratio: float = FLICKER_RATIO) -> np.ndarray:
    """Correlation times [s] of a Gauss-Markov flicker sum: tau_min, r tau_min, ... <= tau_max
    (tau_min at least one period)."""
    lo = max(tau_min_s, period_s)
    count = max(1, int(math.floor(math.log(max(tau_max_s, lo) / lo) / math.log(ratio))) + 1)
    return lo * ratio ** np.arange(count)


def flicker_rate(rng: np.random.Generator, n: int, period_s: float, b: np.ndarray | float,
                 tau_min_s: float, tau_max_s: float, ratio: float = FLICKER_RATIO,
                 leading: tuple[int, ...] = ()) -> np.ndarray:
    """(*leading, n, 3) flicker rate of coefficient b (scalar or per axis (3,)) per sample:
    Gauss-Markov processes of variance b^2 ln(ratio) / pi each (their Lorentzians sum to
    b^2 / (pi f) over the band)."""
    taus = flicker_poles(period_s, tau_min_s, tau_max_s, ratio)
    phi = np.exp(-period_s / taus)
    gain = math.sqrt(math.log(ratio) / math.pi) * np.sqrt(1.0 - phi * phi)
    reps = int(np.prod(leading)) if leading else 1
    out = np.empty((reps, n, 3))
    for r in range(reps):
        out[r] = _gauss_markov_sum(rng.standard_normal((n, len(taus), 3)), phi, gain)
    out *= np.broadcast_to(np.asarray(b, float), (3,))
    return out.reshape(*leading, n, 3) if leading else out[0]


def adjoint_gains(a: np.ndarray, d: np.ndarray, m: np.ndarray) -> np.ndarray:
    """(K, J, 3) gains G of a linear functional y = sum_k M_k x_(k+1) of the error model's
    state (x_(k+1) = A x_k + D u_k, x_0 = 0) written in its inputs: y = sum_m G_m u_m.

    a (8, 8): one-step transition; d (8, 3): response of one step to the held input u (body);
    m (K, J, 8): the functional's weights on x_1 .. x_K. The adjoint recursion
    S_m = M_m + S_(m+1) A, G_m = S_m D costs K small products instead of one propagation per
    realisation.
    """
    k = m.shape[0]
    out = np.empty((k, m.shape[1], d.shape[1]))
    s = np.zeros(m.shape[1:])
    for i in range(k - 1, -1, -1):
        s = m[i] + s @ a
        out[i] = s @ d
    return out


@numba.njit(cache=True)
def _lagged_cross(g: np.ndarray, phi: float) -> np.ndarray:
    """(P,) sum_m g[m] h[m] per column of g (K, P), h the first-order filter of g along axis 0:
    h_0 = 0, h_m = phi (h_(m-1) + g_(m-1)).

    Our own loop rather than ``scipy.signal.lfilter([0, phi], [1, -phi], g)``: importing
    scipy.signal (it pulls in scipy.stats and more) cost more than a third of the scipy import
    time of every ``pipeline process`` run for this one recursion; the same sums to rounding
    (tests/nav/test_coloured.py checks the variance against the explicit quadratic form)."""
    k, p = g.shape
    out = np.zeros(p)
    for c in range(p):
        h = 0.0
        acc = 0.0
        for m in range(1, k):
            h = phi * (h + g[m - 1, c])
            acc += g[m, c] * h
        out[c] = acc
    return out


def flicker_variance(g: np.ndarray, step_s: float, b: np.ndarray) -> np.ndarray:
    """Variance of y_j = sum_(m, a) g[m, j, a] u[m, a] when u is flicker of coefficient b
    (per axis (3,), rad/s) on the grid: the Gauss-Markov sum of :func:`flicker_rate` with
    correlation times from one step to the grid's span (ratio 10), each pole stationary with
    variance b^2 ln(10) / pi and autocorrelation phi^|i - l|, axes independent.

    Per pole, g^T R g = sum g_m^2 + 2 sum_m g_m h_m with h_m = phi (h_(m-1) + g_(m-1)): one
    first-order filter along the grid (O(K), exact) instead of realisations.
    """
    ratio = 10.0
    taus = flicker_poles(step_s, step_s, g.shape[0] * step_s, ratio)
    flat = np.ascontiguousarray(g.reshape(g.shape[0], -1), dtype=float)
    var = np.zeros(g.shape[1:])
    for phi in np.exp(-step_s / taus):
        var += (np.sum(flat * flat, axis=0)
                + 2.0 * _lagged_cross(flat, float(phi))).reshape(g.shape[1:])
    var *= math.log(ratio) / math.pi
    return var @ (np.asarray(b, float) ** 2)


def random_walk_variance(g: np.ndarray, step_s: float, k: np.ndarray) -> np.ndarray:
    """Variance of y_j = sum_(m, a) g[m, j, a] u[m, a] when u is a rate random walk of
    coefficient k (per axis (3,), rad/s/sqrt(s)) from 0 at the grid's start: u_m = sum_(l<=m)
    w_l, var(w_l) = k^2 step, so y = sum_l w_l sum_(m>=l) g_m."""
    tail = np.cumsum(g[::-1], axis=0)[::-1]
    return step_s * np.sum(tail * tail, axis=0) @ (np.asarray(k, float) ** 2)


def coloured_sigma(g: np.ndarray, step_s: float, b_radps: np.ndarray,
                   k_radps_per_sqrts: np.ndarray) -> dict[str, list[float]]:
    """1 sigma [deg/h] of each output of y = sum_m G_m u_m (g (K, J, 3) from
    :func:`adjoint_gains`) per coloured term that is non-zero: "bias_instability" (flicker of
    coefficient B per axis) and "rate_random_walk" (K per axis, starting at 0: a constant is
    the bias itself). Exact variances of the processes :func:`flicker_rate` and a cumulated
    white rate would realise."""
    out: dict[str, list[float]] = {}
    b = np.asarray(b_radps, float)
    k = np.asarray(k_radps_per_sqrts, float)
    if np.any(b > 0):
        out["bias_instability"] = (np.sqrt(flicker_variance(g, step_s, b))
                                   * DPH_PER_RADPS).tolist()
    if np.any(k > 0):
        out["rate_random_walk"] = (np.sqrt(random_walk_variance(g, step_s, k))
                                   * DPH_PER_RADPS).tolist()
    return out


def _exp_kernel_integral(u: np.ndarray, tau_s: float) -> np.ndarray:
    """H(u) = tau^2 e^(-|u|/tau) + tau |u|, whose second derivative is e^(-|u|/tau)."""
    a = np.abs(u)
    return tau_s * tau_s * np.exp(-a / tau_s) + tau_s * a


def _double_integral(h, first_s: np.ndarray, end_s: np.ndarray) -> np.ndarray:
    """(W, W) int_(window i) int_(window j) h''(s - t) dt ds from an even antiderivative h:
    H(b_i - a_j) - H(a_i - a_j) - H(b_i - b_j) + H(a_i - b_j) (any overlap)."""
    a, b = first_s[:, None], end_s[:, None]
    return h(b - a.T) - h(a - a.T) - h(b - b.T) + h(a - b.T)


def window_mean_shapes(first_s: np.ndarray, end_s: np.ndarray, tau_min_s: float,
                       tau_max_s: float, ratio: float = FLICKER_RATIO
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(W, W) covariances of the means of W windows [first_s, end_s) (record seconds) of one
    axis's coloured rate, per unit coefficient: (flicker of B = 1, random walk of K = 1).

    Flicker: the Gauss-Markov sum of :func:`flicker_rate` (correlation times
    :func:`flicker_poles` from ``tau_min_s`` to ``tau_max_s``, each of variance ln(ratio) / pi,
    autocorrelation e^(-|s - t| / tau)); random walk: W(t) with var K^2 t from 0 at record
    second 0, covariance K^2 min(s, t). Both in closed form for continuous time (the rate is
    held over each sample; the windows here are seconds long against 0.01-s samples):
    int int e^(-|s-t|/tau) through H(u) = tau^2 e^(-|u|/tau) + tau |u| (H'' the kernel) and
    min(s, t) = (s + t - |s - t|) / 2 through |u|^3 / 6, divided by the windows' lengths.
    Multiply by B^2 and K^2 (the units of B and K squared) for the covariance of the means.
    """
    a = np.asarray(first_s, float)
    b = np.asarray(end_s, float)
    length = b - a
    flick = np.zeros((len(a), len(a)))
    for tau in flicker_poles(tau_min_s, tau_min_s, tau_max_s, ratio):
        flick += _double_integral(lambda u, t=float(tau): _exp_kernel_integral(u, t), a, b)
    flick *= math.log(ratio) / math.pi
    sq = b * b - a * a
    linear = (length[None, :] * sq[:, None] + length[:, None] * sq[None, :]) / 4.0
    walk = linear - 0.5 * _double_integral(lambda u: np.abs(u) ** 3 / 6.0, a, b)
    norm = np.outer(length, length)
    return flick / norm, walk / norm


def attitude_floors(c_ref: np.ndarray, lat_rad: float, heading_sigma_rad: float,
                    tilt_sigma_rad: float) -> dict[str, np.ndarray]:
    """1 sigma [rad/s] per body axis of the Earth rate's projection error from a reference
    heading error (``heading_reference``) and a level error (``levelling``), independent."""
    w = earth_rate_enu(lat_rad)
    m = -skew(w)  # Phi x w = -w x Phi
    c = np.asarray(c_ref, float)
    out = {}
    for name, var in (("heading_reference", np.array([0.0, 0.0, heading_sigma_rad**2])),
                      ("levelling", np.array([tilt_sigma_rad**2, tilt_sigma_rad**2, 0.0]))):
        cov_enu = m @ np.diag(var) @ m.T
        out[name] = np.sqrt(np.maximum(np.diag(c.T @ cov_enu @ c), 0.0))
    return out


@dataclass(frozen=True)
class SigmaBudget:
    """1 sigma contributions of one estimate per body axis [deg/h] (:data:`SIGMA_TERMS`)
    and their root sum of squares (independent terms)."""

    terms_dph: dict[str, np.ndarray]

    @property
    def total_dph(self) -> np.ndarray:
        return np.sqrt(sum(np.asarray(v, float) ** 2 for v in self.terms_dph.values()))

    @property
    def dominant(self) -> list[str]:
        """Per axis, the name of the largest contribution."""
        names = list(self.terms_dph)
        vals = np.stack([self.terms_dph[n] for n in names])
        return [names[i] for i in np.argmax(vals, axis=0)]


def sigma_budget(white_dph: np.ndarray, coloured_dph: Mapping[str, Sequence[float] | np.ndarray],
                 floors_radps: dict[str, np.ndarray]) -> SigmaBudget:
    """Every term of :data:`SIGMA_TERMS` (absent ones 0) in deg/h."""
    terms = {n: np.zeros(3) for n in SIGMA_TERMS}
    terms["white"] = np.asarray(white_dph, float)
    for n, v in coloured_dph.items():
        terms[n] = np.asarray(v, float)
    for n, v in floors_radps.items():
        terms[n] = np.asarray(v, float) * DPH_PER_RADPS
    return SigmaBudget(terms)
