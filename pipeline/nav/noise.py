"""Noise analysis of a record: the IEEE Std 952 terms of all six axes, and the white levels.

:func:`analyse_noise` / :class:`NoiseAccumulator` (chunk by chunk) give a
:class:`NoiseAnalysis`: the overlapping Allan variance (:mod:`pipeline.nav.allan`) and the
fitted terms with 68 % intervals (:mod:`pipeline.nav.noise_terms`). The white levels the
estimators' sigmas use (:func:`noise_levels_of`) are the white terms N of that same fit, so the
1 sigma budget and the certificate's N are one estimate.

Inputs are per-sample increments (angle [rad] or velocity [m/s], body axes, (N, 3)) at a fixed
period; outputs are SI: Allan deviation of the rate [rad/s or m/s^2], angle random walk ARW
[rad/sqrt(s)], velocity random walk VRW [m/s/sqrt(s)].

A constant bias does not enter Allan variance at all; slow drift goes to B, K and R; coarse
quantisation goes to Q; structure the five terms lack at the short taus (the PSINS record's
dither and filters) is left out of the fit by its chi-square test (:mod:`pipeline.nav.
noise_terms`). So N is robust to all of them.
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


@dataclass(frozen=True)
class NoiseLevels:
    """White-noise levels of a record per body axis X, Y, Z: the N of the IEEE 952 fit
    (:class:`NoiseAnalysis`), the one estimate the estimators' sigmas and the certificate use.

    arw_radpss: gyro angle random walk [rad/sqrt(s)]; vrw_mpss: accel velocity random walk
    [m/s/sqrt(s)]; arw_bounded, vrw_bounded (3,) bool: axes where the fit found no white part
    (a vibrating base, coarse quantisation) and the level is its upper bound instead (every
    other term only adds to the Allan variance, so N^2 / tau is below the measured AVAR's 84 %
    bound at every tau).
    """

    arw_radpss: np.ndarray
    vrw_mpss: np.ndarray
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


def noise_levels(dtheta_rad: np.ndarray, dv_mps: np.ndarray, period_s: float) -> NoiseLevels:
    """Gyro ARW and accel VRW of a record from its own increments (body axes): the white
    terms of :func:`analyse_noise` (:func:`noise_levels_of`)."""
    return noise_levels_of(analyse_noise(dtheta_rad, dv_mps, period_s))


def noise_levels_of(analysis: NoiseAnalysis) -> NoiseLevels:
    """The white levels of an analysis: N of each axis, or its upper bound where N is not
    resolved (so a sigma built on it errs on the safe side), flagged."""
    def white(axes: tuple[AxisNoise, ...]) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([ax.white.value for ax in axes]),
                np.array([not ax.white.resolved for ax in axes]))

    arw, arw_bounded = white(analysis.gyro)
    vrw, vrw_bounded = white(analysis.accel)
    return NoiseLevels(arw_radpss=arw, vrw_mpss=vrw, arw_bounded=arw_bounded,
                       vrw_bounded=vrw_bounded)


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
    return analysis_with_tables(
        allan, allan.n_samples, edf_table(allan.m, allan.stride, allan.n_samples),
        covariance_basis(allan.taus_s, allan.m, allan.stride, allan.n_samples))


def analysis_with_tables(allan: AllanVariance, n_samples: int, edf: dict[int, np.ndarray],
                         cov: np.ndarray) -> NoiseAnalysis:
    """Fit the six columns of ``allan`` with its EDF and covariance tables given (those of one
    record, or of several spans combined: :mod:`pipeline.nav.allan_spans`); ``n_samples`` the
    record length the correlated terms' covariance takes.

    Raises:
        PipelineError: ``allan`` does not hold six columns.
    """
    if allan.avar.shape[1] != 6:
        raise PipelineError(f"noise analysis: {allan.avar.shape[1]} columns: expected 6 "
                            "(gyro X, Y, Z, accelerometer X, Y, Z)")
    fits = [fit_axis(allan.taus_s, allan.m, allan.stride, allan.avar[:, j], n_samples,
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

    def allan(self) -> AllanVariance:
        """The Allan variance of everything fed so far (what :meth:`result` fits)."""
        return self._acc.result()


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
