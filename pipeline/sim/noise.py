"""The simulator's coloured sensor errors: IEEE Std 952 terms other than white noise.

Each function returns what it adds to the true rate (rad/s, m/s^2) or does to the increments;
:func:`pipeline.sim.record.simulate_record` draws them after its own draws, so records with
these terms off are the same as before they existed. Coefficients as in
:mod:`pipeline.nav.noise_terms` (SI):

- bias instability B: flicker rate noise, one-sided PSD B^2 / (pi f) (Allan variance floor
  (2 ln 2 / pi) B^2, min ADEV 0.664 B) between 1 / (2 pi tau_max) and 1 / (2 pi tau_min),
  made as a sum of first-order Gauss-Markov processes
  (:func:`pipeline.nav.coloured.flicker_rate`) with correlation times spaced by a factor
  r = 3 from tau_min to tau_max, each of variance B^2 ln(r) / pi: the sum of their Lorentzians
  4 s^2 tau / (1 + (2 pi f tau)^2) over log-spaced tau is s^2 / (f ln r).
- rate ramp R: R t (record time t).
- temperature sensitivity: coefficient x (temperature - reference), on the noise-free curve.
- quantization Q: the unit counts angle (velocity) in steps q = sqrt(6) Q and reports the
  change of the count each sample; the count is the running total rounded with a fresh
  uniform dither (floor(total / q + u), u uniform in [0, 1)), so that the angle error e_n is
  exactly IEEE 952's quantization noise: white (E[e_n | everything before] = 0, so the errors
  of different samples are uncorrelated and uncorrelated with the signal) with variance
  E[f (1 - f)] q^2 = q^2 / 6 = Q^2 (f: the total's fractional step, uniform once the noise
  has moved it), which gives the Allan variance 3 Q^2 / tau^2 at every tau.
  Why the dither: plain cumulative rounding (floor(total / q + 1/2), step sqrt(12) Q, as
  before) leaves an error that is uniform but correlated between neighbouring samples, with
  rho_k = (6 / pi^2) sum_j exp(-2 pi^2 j^2 k s^2 / q^2) cos(2 pi j k c / q) / j^2 (s: the
  per-sample noise, c: the constant per-sample increment such as Earth rate or gravity), so
  its first-tau Allan variance is 3 Q^2 (1 - 4 rho_1 / 3 + rho_2 / 3) / tau^2, not 3 Q^2 /
  tau^2: at s = 0.4 q that moved the fitted Q by -1.7 % to +1.7 % with the axis' Earth-rate
  increment (``benchmarks/noise.py``: gyro X, Y, Z -1.4 %, +2.0 %, -1.4 % over 8 seeds, where
  the Earth-rate increments are 0.07, 0.51, 0.91 steps), twice the 68 % interval of Q.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipeline.nav.coloured import flicker_poles, flicker_rate

__all__ = ["flicker_poles", "flicker_rate", "quantize_increments"]

@numba.njit(cache=True)
def _quantize(inc: np.ndarray, step: float, dither: np.ndarray) -> np.ndarray:
    n, k = inc.shape
    out = np.empty((n, k))
    for j in range(k):
        total = 0.0
        count_prev = 0.0
        for i in range(n):
            total += inc[i, j]
            count = math.floor(total / step + dither[i, j])
            out[i, j] = (count - count_prev) * step
            count_prev = count
    return out


def quantize_increments(inc: np.ndarray, q_coeff: float,
                        rng: np.random.Generator) -> np.ndarray:
    """Increments (n, k) as a dithered counter of step sqrt(6) Q reports them (module
    docstring); draws the dither from ``rng`` only when Q > 0."""
    if q_coeff <= 0:
        return inc
    dither = rng.random(np.shape(inc))
    return _quantize(np.ascontiguousarray(inc, dtype=float), math.sqrt(6.0) * q_coeff, dither)
