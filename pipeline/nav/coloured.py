"""What a bias estimate's 1 sigma owes to more than white noise: coloured terms and floors.

Body axes X right, Y forward, Z up; rad/s inside, deg/h in :class:`SigmaBudget`.

Coloured gyro noise (the record's own IEEE 952 terms, :mod:`pipeline.nav.noise_terms`): bias
instability B as flicker (a sum of first-order Gauss-Markov processes, one-sided PSD
B^2 / (pi f), the same construction the simulator uses) and rate random walk K. An estimate
is scored against the true bias *averaged over its own window*; a plain mean over the window
(the direct estimate) meets that by construction, but the loop and the free-inertial fit
weight the window unevenly, so a wandering bias leaves an error. It is evaluated by
realisations of the coloured rate on the estimator's 1-s grid, pushed through the same linear
error model (:class:`pipeline.nav.estimators.LoopErrorModel`) and the same fit as the white
noise, minus each realisation's window mean.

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

from pipeline.nav.earth import earth_rate_enu
from pipeline.nav.rotations import skew
from pipeline.units import DPH_PER_RADPS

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


def coloured_realisations(rng: np.random.Generator, n_real: int, n_steps: int, step_s: float,
                          b_radps: np.ndarray, k_radps_per_sqrts: np.ndarray
                          ) -> dict[str, np.ndarray]:
    """(n_real, n_steps, 3) body gyro rate errors [rad/s] on a grid, per coloured term that is
    non-zero: "bias_instability" (flicker of coefficient B per axis, correlation times from one
    step to the grid's span, ratio 10 to keep it cheap) and "rate_random_walk" (K per axis,
    starting at 0: a constant is the bias itself)."""
    out: dict[str, np.ndarray] = {}
    b = np.asarray(b_radps, float)
    k = np.asarray(k_radps_per_sqrts, float)
    if np.any(b > 0):
        out["bias_instability"] = flicker_rate(rng, n_steps, step_s, b, step_s,
                                               n_steps * step_s, ratio=10.0,
                                               leading=(n_real,))
    if np.any(k > 0):
        steps = rng.standard_normal((n_real, n_steps, 3)) * (k * math.sqrt(step_s))
        out["rate_random_walk"] = np.cumsum(steps, axis=1)
    return out


def propagate(a: np.ndarray, b_eps: np.ndarray, c_ref: np.ndarray,
              u_body: np.ndarray) -> np.ndarray:
    """(R, K + 1, 8) response of the linear error model x' = A x + B_eps (C u) to gyro rate
    errors u_body (R, K, 3) held over each grid step, from x = 0 (A (8, 8), B_eps (8, 3): the
    model's one-step transition and constant-input response to a gyro error)."""
    r, k, _ = u_body.shape
    u_enu = u_body @ np.asarray(c_ref, float).T
    drive = u_enu @ b_eps.T  # (R, K, 8)
    x = np.zeros((r, k + 1, a.shape[0]))
    at = a.T
    for i in range(k):
        x[:, i + 1] = x[:, i] @ at + drive[:, i]
    return x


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
