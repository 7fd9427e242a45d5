"""IEEE Std 952 Annex C's correlated (first-order Markov) and sinusoidal terms as columns of
the noise fit.

Three terms, each linear in its variance for a given time T [s] (docs/method.md derives the
first two; SI, per axis):

- ``angle_markov``, a bounded angle: the angle (velocity) error itself is a first-order Markov
  process of variance s^2 [rad^2 | (m/s)^2], R(u) = s^2 e^{-|u|/T}, so that

      AVAR(tau) = s^2 (3 - 4 e^{-tau/T} + e^{-2 tau/T}) / tau^2,

  white rate (2 s^2 / (T tau)) for tau << T, white angle (3 s^2 / tau^2, quantization of
  Q = s) for tau >> T: a slope that steepens from -1/2 to -1 (the PSINS laser-gyro record's,
  whose dither and loops bound the angle);
- ``markov``, a correlated rate: the rate error is a first-order Markov process of variance
  sigma^2 [rad^2/s^2 | m^2/s^4], R(u) = sigma^2 e^{-|u|/T}, so that

      AVAR(tau) = (2 sigma^2 T / tau) (1 - (T / (2 tau)) (3 - 4 e^{-tau/T} + e^{-2 tau/T})),

  rate random walk (2 sigma^2 tau / (3 T)) for tau << T and white rate (2 sigma^2 T / tau)
  for tau >> T (IEEE 952 Annex C, correlated noise, with q_c^2 = 2 sigma^2 / T);
- ``sine``, a vibration line: the rate error is A sin(2 pi t / T + phi) of amplitude A
  [rad/s | m/s^2] and period T = 1 / f0, so that (IEEE 952 Annex C, sinusoidal noise)

      AVAR(tau) = A^2 sin^4(pi tau / T) / (pi tau / T)^2,

  rising as tau^2 below T / 3, peaking at tau = 0.371 T (ADEV 0.725 A), then falling as the
  envelope A^2 / (pi tau / T)^2 with zeros at the multiples of T. It is deterministic: it adds
  nothing to the Allan estimates' scatter of its own (:mod:`pipeline.nav.allan_cov` covers the
  random terms; its cross term with them is left out, as the rate ramp's is).

EDF: at each tau the term is taken as the power law it follows there (:func:`markov_alpha`).
"""

from __future__ import annotations

import numpy as np

#: The correlated terms, in the order of their columns after the five IEEE terms.
MARKOV_TERMS = ("angle_markov", "markov")
#: The sinusoidal term, the column after the correlated ones.
SINE_TERM = "sine"
#: Every term beyond the five, in column order.
EXTRA_TERMS = (*MARKOV_TERMS, SINE_TERM)
#: tau / T of the sinusoid's Allan deviation peak (the root of tan x = 2 x, x = pi tau / T).
SINE_PEAK = 0.3710
#: x = tau / T below which the Markov rate's column is summed by its series (the closed form
#: loses digits there: 1 - (3 - 4 e^-x + e^-2x) / (2 x) = x^2 / 3 - ...).
SERIES_BELOW = 1e-2


def decay_shape(x: np.ndarray) -> np.ndarray:
    """3 - 4 e^{-x} + e^{-2x}, without the loss of digits at small x (x = tau / T): the shape
    both terms' Allan variances share."""
    return -4.0 * np.expm1(-x) + np.expm1(-2.0 * x)


def markov_column(term: str, taus_s: np.ndarray, corr_s: float) -> np.ndarray:
    """(T,) AVAR per unit variance of ``term`` (:data:`MARKOV_TERMS`) with correlation time
    ``corr_s`` [s] (for the sinusoid its period) at ``taus_s`` [s] (module docstring)."""
    t = np.asarray(taus_s, float)
    x = t / float(corr_s)
    if term == "angle_markov":
        return decay_shape(x) / t**2
    if term == SINE_TERM:
        arg = np.pi * x
        return np.sin(arg) ** 4 / arg**2
    if term != "markov":
        raise ValueError(f"unknown Markov term {term!r}")
    safe = np.maximum(x, SERIES_BELOW)
    closed = 1.0 - decay_shape(safe) / (2.0 * safe)
    series = x**2 / 3.0 - x**3 / 4.0 + 7.0 * x**4 / 60.0 - x**5 / 24.0
    return 2.0 * corr_s / t * np.where(x < SERIES_BELOW, series, closed)


def markov_alpha(term: str, taus_s: np.ndarray, corr_s: float) -> np.ndarray:
    """(T,) power-law exponent of the rate PSD the term follows at each tau
    (:data:`pipeline.nav.allan.ALPHA`): the bounded angle white rate (0) below T, white angle
    (2) above; the Markov rate a random walk (-2) below T, white rate (0) above. The sinusoid,
    deterministic, is given the white angle's (2) at every tau: of the power laws the one whose
    estimates scatter least, the nearest to a term that adds no scatter of its own."""
    below = np.asarray(taus_s, float) < float(corr_s)
    if term == SINE_TERM:
        return np.full(below.shape, 2)
    if term == "angle_markov":
        return np.where(below, 0, 2)
    return np.where(below, -2, 0)
