"""Noise analysis of a record: the IEEE Std 952 terms of all six axes, and the white levels.

:func:`analyse_noise` / :class:`NoiseAccumulator` (chunk by chunk) give a
:class:`NoiseAnalysis`: the overlapping Allan variance (:mod:`pipeline.nav.allan`) and the
fitted terms with 68 % intervals (:mod:`pipeline.nav.noise_terms`). The rest of this module is
the white-level fit the estimators' sigmas have used so far (:func:`noise_levels`).

Inputs are per-sample increments (angle [rad] or velocity [m/s], body axes, (N, 3)) at a fixed
period; outputs are SI: Allan deviation of the rate [rad/s or m/s^2], angle random walk ARW
[rad/sqrt(s)], velocity random walk VRW [m/s/sqrt(s)].

The white level is fitted to the Allan variance over octave-spaced taus with the standard terms

    AVAR(tau) = 3 Q^2 / tau^2  +  N^2 / tau  +  B^2  +  K^2 tau / 3

(quantisation Q, white noise N, a flat bias-instability floor B, rate random walk K), weighted
by the number of independent samples at each tau. A constant bias does not enter Allan
variance at all; slow drift goes to B and K; coarse quantisation with cumulative rounding (the
PSINS record: window sums exact, single samples coarse) goes to Q. So N is robust to all three.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core import timing
from pipeline.core.errors import PipelineError
from pipeline.core.units import DEG_PER_RAD, SQRTS_PER_SQRTH
from pipeline.nav.allan import (
    DEFAULT_OVERLAP,
    AllanAccumulator,
    AllanVariance,
    octave_max_m,
)
from pipeline.nav.nnls import nnls
from pipeline.nav.noise_terms import AxisNoise, covariance_basis, edf_table, fit_axis


def octave_taus(n_samples: int, period_s: float, max_fraction: float = 0.1) -> np.ndarray:
    """Octave-spaced cluster sizes m = 1, 2, 4, ... with m <= max_fraction * N, as tau [s]."""
    m_max = max(1, int(n_samples * max_fraction))
    m = 2 ** np.arange(int(np.floor(np.log2(m_max))) + 1)
    return m * period_s


def allan_deviation(increments: np.ndarray, period_s: float,
                    taus_s: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of the rate whose per-sample increments are given.

    Args:
        increments: (N,) or (N, k) increments per sample (angle [rad] or velocity [m/s]).
        period_s: sample period [s].
        taus_s: averaging times [s] (multiples of the period); default octave-spaced.
    Returns:
        (taus_s (T,), adev (T,) or (T, k)) in increment units per second (rad/s or m/s^2).
    """
    x = np.asarray(increments, dtype=float)
    squeeze = x.ndim == 1
    if squeeze:
        x = x[:, None]
    n = x.shape[0]
    if n < 3:
        raise PipelineError(f"allan_deviation: expected at least 3 samples, got {n}")
    if taus_s is None:
        taus_s = octave_taus(n, period_s)
    m_all = np.maximum(1, np.round(np.asarray(taus_s, float) / period_s).astype(np.int64))
    m_all = m_all[2 * m_all < n]
    # Integrated signal with a zero in front; subtract the mean increment first so a large
    # constant (Earth rate, gravity) does not cost float precision in the cumulative sum.
    theta = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x - x.mean(axis=0), axis=0)])
    adev = np.empty((len(m_all), x.shape[1]))
    for i, m in enumerate(m_all):
        d = theta[2 * m:] - 2.0 * theta[m:-m] + theta[: -2 * m]
        tau = m * period_s
        adev[i] = np.sqrt(np.mean(d * d, axis=0) / (2.0 * tau * tau))
    taus = m_all * period_s
    return taus, (adev[:, 0] if squeeze else adev)


@dataclass
class WhiteNoiseFit:
    """Fitted Allan-variance terms per axis (see module docstring), SI units.

    white: N per axis [unit/sqrt(s)] (ARW rad/sqrt(s) for gyros, VRW m/s/sqrt(s) for accels);
    quantisation: Q per axis [unit] (angle or velocity); instability: B [unit/s];
    rate_random_walk: K [unit/s^1.5]; taus_s, adev: the Allan deviation it was fitted to.
    """

    white: np.ndarray
    quantisation: np.ndarray
    instability: np.ndarray
    rate_random_walk: np.ndarray
    taus_s: np.ndarray
    adev: np.ndarray


def _fit_terms(design: np.ndarray, avar: np.ndarray, rel_sd: np.ndarray) -> tuple[np.ndarray,
                                                                                   float]:
    """Weighted NNLS of one axis; returns (coefficients, chi^2 per point)."""
    model = avar.copy()
    c = np.zeros(design.shape[1])
    for _ in range(3):
        w = 1.0 / (np.maximum(model, 1e-300) * rel_sd)
        c, _ = nnls(design * w[:, None], avar * w)
        new_model = design @ c
        if not np.all(new_model > 0):
            break
        model = new_model
    chi2 = float(np.mean(((avar - model) / (model * rel_sd)) ** 2)) if np.all(model > 0) else np.inf
    return c, chi2


def fit_white_noise(increments: np.ndarray, period_s: float,
                    max_fraction: float = 0.1, chi2_max: float = 4.0) -> WhiteNoiseFit:
    """Fit the Allan-variance terms to octave taus and return the white level N per axis.

    Relative standard error of an overlapping Allan variance at cluster size m over N samples is
    about sqrt(4 m / (3 N)) (white noise, 1.5 N/m degrees of freedom); that weights the fit, and
    two reweighting passes put the fitted model, not the noisy data, in the weights (no downward
    bias). Quantisation with cumulative rounding of a slowly wandering residual is correlated
    over (q/N)^2 samples and only follows 3Q^2/tau^2 above that, so the shortest taus are
    dropped octave by octave until the model fits (chi^2 per point <= ``chi2_max``).
    """
    x = np.asarray(increments, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    n = x.shape[0]
    taus, adev = allan_deviation(x, period_s, octave_taus(n, period_s, max_fraction))
    return _fit_white(taus, adev, n, period_s, chi2_max)


def _fit_white(taus: np.ndarray, adev: np.ndarray, n: int, period_s: float,
               chi2_max: float = 4.0) -> WhiteNoiseFit:
    """The fit of :func:`fit_white_noise` to a given Allan deviation (T, k) at taus (T,) of a
    record of ``n`` samples."""
    avar = adev**2
    m = taus / period_s
    rel_sd = np.sqrt(4.0 * m / (3.0 * n))
    design = np.stack([3.0 / taus**2, 1.0 / taus, np.ones_like(taus), taus / 3.0], axis=1)
    coef = np.zeros((adev.shape[1], 4))
    for j in range(adev.shape[1]):
        for start in range(max(1, len(taus) - 4)):
            c, chi2 = _fit_terms(design[start:], avar[start:, j], rel_sd[start:])
            if chi2 <= chi2_max:
                break
        coef[j] = c
    return WhiteNoiseFit(
        white=np.sqrt(coef[:, 1]),
        quantisation=np.sqrt(coef[:, 0]),
        instability=np.sqrt(coef[:, 2]),
        rate_random_walk=np.sqrt(coef[:, 3]),
        taus_s=taus,
        adev=adev,
    )


@dataclass(frozen=True)
class NoiseLevels:
    """White-noise levels of a record per body axis X, Y, Z.

    arw_radpss: gyro angle random walk [rad/sqrt(s)]; vrw_mpss: accel velocity random walk
    [m/s/sqrt(s)]; gyro_fit / accel_fit: the full Allan fits they came from; arw_bounded,
    vrw_bounded (3,) bool: axes where the fit found no white part (a vibrating base, coarse
    quantisation) and the level is its upper bound instead (:func:`white_upper_bound`).
    """

    arw_radpss: np.ndarray
    vrw_mpss: np.ndarray
    gyro_fit: WhiteNoiseFit
    accel_fit: WhiteNoiseFit
    arw_bounded: np.ndarray
    vrw_bounded: np.ndarray

    @property
    def arw_dpsh(self) -> np.ndarray:
        """ARW [deg/sqrt(h)]."""
        return self.arw_radpss * DEG_PER_RAD * SQRTS_PER_SQRTH

    @property
    def vrw_mpsh(self) -> np.ndarray:
        """VRW [m/s/sqrt(h)]."""
        return self.vrw_mpss * SQRTS_PER_SQRTH


def white_upper_bound(fit: WhiteNoiseFit) -> np.ndarray:
    """min over tau of adev(tau) sqrt(tau) per axis: white noise alone gives N / sqrt(tau), and
    every other term only adds to the Allan variance, so this bounds N from above."""
    return np.min(fit.adev * np.sqrt(fit.taus_s)[:, None], axis=0)


def _white_or_bound(fit: WhiteNoiseFit) -> tuple[np.ndarray, np.ndarray]:
    bounded = ~(fit.white > 0.0)
    return np.where(bounded, white_upper_bound(fit), fit.white), bounded


@timing.timed("noise")
def noise_levels(dtheta_rad: np.ndarray, dv_mps: np.ndarray, period_s: float) -> NoiseLevels:
    """Gyro ARW and accel VRW of a record from its own increments (body axes).

    Where an axis shows no white part, its level is the upper bound of
    :func:`white_upper_bound` (so a sigma built on it errs on the safe side) and flagged.
    """
    g = fit_white_noise(dtheta_rad, period_s)
    a = fit_white_noise(dv_mps, period_s)
    arw, arw_bounded = _white_or_bound(g)
    vrw, vrw_bounded = _white_or_bound(a)
    return NoiseLevels(arw_radpss=arw, vrw_mpss=vrw, gyro_fit=g, accel_fit=a,
                       arw_bounded=arw_bounded, vrw_bounded=vrw_bounded)


def noise_levels_from_allan(allan: AllanVariance, max_fraction: float = 0.1) -> NoiseLevels:
    """:func:`noise_levels` from the six columns (gyro X, Y, Z, accelerometer X, Y, Z) of an
    Allan variance already accumulated (:class:`NoiseAccumulator`, the same pass as the
    IEEE 952 terms): the same octave taus (m <= ``max_fraction`` N, 2 m < N) and fit. Equal
    to :func:`noise_levels` where the accumulator is fully overlapping (m <= its overlap,
    64); above it the strided estimate (EDF within 1 %) moves the white level by a small
    fraction of its own uncertainty."""
    n = int(allan.n_samples)
    m_max = max(1, int(n * max_fraction))
    sel = (allan.m <= m_max) & (2 * allan.m < n)
    if not np.any(sel):
        raise PipelineError(f"noise levels: {n} samples: expected at least 3")
    taus = allan.taus_s[sel]
    adev = np.sqrt(allan.avar[sel])
    fits = [_fit_white(taus, adev[:, cols], n, allan.period_s) for cols in (slice(0, 3),
                                                                          slice(3, 6))]
    arw, arw_bounded = _white_or_bound(fits[0])
    vrw, vrw_bounded = _white_or_bound(fits[1])
    return NoiseLevels(arw_radpss=arw, vrw_mpss=vrw, gyro_fit=fits[0], accel_fit=fits[1],
                       arw_bounded=arw_bounded, vrw_bounded=vrw_bounded)


# --- IEEE Std 952 terms of every axis (the ``noise`` record, the certificate) ------------------

#: Sensors of a :class:`NoiseAnalysis`, in column order: gyro X, Y, Z then accelerometer X, Y, Z.
SENSORS = ("gyro", "accel")


@dataclass(frozen=True)
class NoiseAnalysis:
    """IEEE Std 952 noise terms of the six body axes (X right, Y forward, Z up) of a record.

    allan: the overlapping Allan variance, columns gyro X, Y, Z [rad^2/s^2] then accelerometer
    X, Y, Z [m^2/s^4]; gyro, accel: one :class:`pipeline.nav.noise_terms.AxisNoise` per axis
    (SI: gyro terms in rad, rad/sqrt(s), rad/s, rad/s/sqrt(s), rad/s^2; accelerometer terms in
    m/s, m/s/sqrt(s), m/s^2, m/s^2/sqrt(s), m/s^3); max_tau_s: the longest tau the record
    supports (the largest octave with one Allan difference: 2 tau <= record length), 0 when the
    record is shorter than two samples.
    """

    allan: AllanVariance
    gyro: tuple[AxisNoise, AxisNoise, AxisNoise]
    accel: tuple[AxisNoise, AxisNoise, AxisNoise]
    max_tau_s: float

    def axes(self, sensor: str) -> tuple[AxisNoise, AxisNoise, AxisNoise]:
        """The three axes of "gyro" or "accel"."""
        return self.gyro if sensor == "gyro" else self.accel

    def adev_band(self, sensor: str, axis: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(adev, lo, hi) (T,) of one column: the Allan deviation and its 68 % interval."""
        col = SENSORS.index(sensor) * 3 + axis
        ax = self.axes(sensor)[axis]
        return (np.sqrt(self.allan.avar[:, col]), np.sqrt(ax.avar_lo), np.sqrt(ax.avar_hi))


def analysis_from_allan(allan: AllanVariance) -> NoiseAnalysis:
    """Fit the terms of all six columns of ``allan`` (gyro X, Y, Z, accel X, Y, Z)."""
    if allan.avar.shape[1] != 6:
        raise PipelineError(f"noise analysis: {allan.avar.shape[1]} columns: expected 6 "
                            "(gyro X, Y, Z, accelerometer X, Y, Z)")
    edf = edf_table(allan.m, allan.stride, allan.n_samples)
    cov = covariance_basis(allan.taus_s, allan.m, allan.stride, allan.n_samples)
    fits = [fit_axis(allan.taus_s, allan.m, allan.stride, allan.avar[:, j], allan.n_samples,
                     edf, cov) for j in range(6)]
    max_tau = float(allan.taus_s[-1]) if len(allan.taus_s) else 0.0
    return NoiseAnalysis(allan=allan, gyro=(fits[0], fits[1], fits[2]),
                         accel=(fits[3], fits[4], fits[5]), max_tau_s=max_tau)


class NoiseAccumulator:
    """Chunk-by-chunk noise analysis: feed (dtheta_rad, dv_mps) chunks (n, 3) in record order,
    then :meth:`result`. ``expected_samples`` sets the longest tau accumulated (the record's
    length, e.g. from the archive's message count); see :class:`AllanAccumulator`."""

    def __init__(self, period_s: float, expected_samples: int,
                 overlap: int | None = DEFAULT_OVERLAP) -> None:
        self._acc = AllanAccumulator(6, period_s, octave_max_m(expected_samples), overlap)

    def update(self, dtheta_rad: np.ndarray, dv_mps: np.ndarray) -> None:
        """Add the next chunk of increments (n, 3) [rad], [m/s]."""
        self._acc.update(dtheta_rad, dv_mps)

    def result(self) -> NoiseAnalysis:
        """The analysis of everything fed so far."""
        return analysis_from_allan(self._acc.result())


@timing.timed("noise")
def analyse_noise(dtheta_rad: np.ndarray, dv_mps: np.ndarray, period_s: float,
                  overlap: int | None = DEFAULT_OVERLAP) -> NoiseAnalysis:
    """Whole-record noise analysis (one :class:`NoiseAccumulator` fed once).

    dtheta_rad, dv_mps: (N, 3) body increments at ``period_s``; N >= 3 (the shortest record
    with an Allan variance at the first tau).
    """
    n = int(np.shape(dtheta_rad)[0])
    if n < 3 or np.shape(dv_mps)[0] != n:
        raise PipelineError(f"noise analysis: {n} gyro and {np.shape(dv_mps)[0]} accelerometer "
                            "samples: expected the same number, at least 3")
    acc = NoiseAccumulator(period_s, n, overlap)
    acc.update(dtheta_rad, dv_mps)
    return acc.result()
