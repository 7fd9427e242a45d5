"""The simulator's coloured sensor errors: IEEE Std 952 terms other than white noise.

Each function returns what it adds to the true rate (rad/s, m/s^2) or does to the increments;
:func:`pipeline.simulate.simulate_record` draws them after its own draws, so records with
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
- quantization Q: the unit counts angle (velocity) in steps q = sqrt(12) Q and reports the
  change of the count each sample (cumulative rounding): the rounding error is uniform with
  variance q^2 / 12 = Q^2 when the per-sample noise is not much smaller than q, which gives
  the Allan variance 3 Q^2 / tau^2.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipeline.nav.coloured import flicker_poles, flicker_rate

__all__ = ["flicker_poles", "flicker_rate", "quantize_increments"]

@numba.njit(cache=True)
def _quantize(inc: np.ndarray, step: float) -> np.ndarray:
    n, k = inc.shape
    out = np.empty((n, k))
    for j in range(k):
        total = 0.0
        count_prev = 0.0
        for i in range(n):
            total += inc[i, j]
            count = math.floor(total / step + 0.5)
            out[i, j] = (count - count_prev) * step
            count_prev = count
    return out


def quantize_increments(inc: np.ndarray, q_coeff: float) -> np.ndarray:
    """Increments (n, k) as a counter of step sqrt(12) Q reports them (cumulative rounding)."""
    if q_coeff <= 0:
        return inc
    return _quantize(np.ascontiguousarray(inc, dtype=float), math.sqrt(12.0) * q_coeff)
