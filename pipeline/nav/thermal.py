"""Temperature sensitivity of the gyro biases, the warm-up, and the record length a target
sigma needs.

Inputs: body gyro increments (N, 3) [rad] at ``period_s`` and the sensor temperature (N,)
[deg C]; everything works on 1-s block means (the unit's temperature changes over minutes).
Outputs in deg/h and deg/h per deg C (:mod:`pipeline.core.units`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.core.units import DPH_PER_RADPS, samples_in

#: Smallest temperature swing [deg C] over the record for which a sensitivity is reported:
#: below it the regression on temperature is mostly a regression on time (drift, warm-up).
MIN_SWING_C = 1.0


def _block_means(x: np.ndarray, per: int) -> np.ndarray:
    k = len(x) // per
    return x[: k * per].reshape(k, per, *x.shape[1:]).mean(axis=1)


@dataclass(frozen=True)
class TempSensitivity:
    """Gyro-bias temperature sensitivity per body axis.

    dph_per_c, sigma_dph_per_c (3,): slope of the 1-s gyro means on temperature and its
    1 sigma (least squares, the residuals' lag-1 correlation widening it); resolved: the swing
    reached :data:`MIN_SWING_C`; swing_c: max - min of the 1-s temperature means; note: the
    report's text when not resolved ("not resolvable: swing X deg C").
    """

    dph_per_c: np.ndarray
    sigma_dph_per_c: np.ndarray
    resolved: bool
    swing_c: float
    note: str


def temperature_sensitivity(dtheta_rad: np.ndarray, temperature_c: np.ndarray,
                            period_s: float) -> TempSensitivity:
    """Regress each gyro's 1-s mean rate on the 1-s mean temperature (see the class)."""
    per = max(1, samples_in(1.0, period_s))
    temp = np.asarray(temperature_c, float)
    ok = np.isfinite(temp)
    return _sensitivity(_block_means(np.asarray(dtheta_rad, float)[ok] / period_s, per),
                        _block_means(temp[ok], per))


def _sensitivity(rate: np.ndarray, t: np.ndarray) -> TempSensitivity:
    """:func:`temperature_sensitivity` from the (K, 3) 1-s mean rates [rad/s] and (K,) 1-s
    mean temperatures [deg C] of the samples with a temperature."""
    swing = float(t.max() - t.min()) if len(t) else 0.0
    if len(t) < 4 or swing <= 0.0:
        zero = np.zeros(3)
        return TempSensitivity(zero, zero, False, swing,
                               f"not resolvable: swing {swing:.2f} deg C")
    tc = t - t.mean()
    sxx = float(tc @ tc)
    slope = (tc @ (rate - rate.mean(axis=0))) / sxx
    resid = rate - rate.mean(axis=0) - np.outer(tc, slope)
    rho = np.array([np.corrcoef(resid[:-1, j], resid[1:, j])[0, 1] if resid[:, j].std() > 0
                    else 0.0 for j in range(3)])
    rho = np.clip(np.nan_to_num(rho), 0.0, 0.99)
    n_eff = len(t) * (1.0 - rho) / (1.0 + rho)
    s2 = (resid**2).sum(axis=0) / max(len(t) - 2, 1)
    sigma = np.sqrt(s2 / sxx * len(t) / np.maximum(n_eff, 1.0))
    resolved = swing >= MIN_SWING_C
    note = "" if resolved else f"not resolvable: swing {swing:.2f} deg C"
    return TempSensitivity(slope * DPH_PER_RADPS, sigma * DPH_PER_RADPS, resolved, swing, note)


def warmup_s(dtheta_rad: np.ndarray, period_s: float, block_s: float = 60.0,
             k_sigma: float = 4.0) -> float:
    """Time from the start [record s] until the gyro output settles: the end of the last
    ``block_s`` block (from the start) whose mean on any axis is more than ``k_sigma`` times
    the block-to-block scatter away from the settled level (the median of the last half's
    blocks; the scatter is the larger of their standard deviation and 1.48 x their median
    absolute deviation). 4 sigma over 1-min blocks: white noise alone crosses it in < 1 % of
    90-min records (3 axes x 45 blocks x 6e-5). 0 for a record that starts settled or is
    shorter than four blocks."""
    per = max(1, samples_in(block_s, period_s))
    return _warmup(_block_means(np.asarray(dtheta_rad, float) / period_s, per), per, period_s,
                   k_sigma)


def _warmup(means: np.ndarray, per: int, period_s: float, k_sigma: float = 4.0) -> float:
    """:func:`warmup_s` from the (K, 3) means [rad/s] of blocks of ``per`` samples."""
    if len(means) < 4:
        return 0.0
    tail = means[len(means) // 2:]
    level = np.median(tail, axis=0)
    scatter = np.maximum(1.4826 * np.median(np.abs(tail - level), axis=0), tail.std(axis=0))
    scatter = np.maximum(scatter, 1e-15)
    off = np.any(np.abs(means - level) > k_sigma * scatter, axis=1)
    first_half = off[: len(means) // 2]
    if not first_half.any():
        return 0.0
    return float((np.flatnonzero(first_half)[-1] + 1) * per * period_s)


class _Means:
    """Means over consecutive groups of ``per`` samples of a stream of blocks (the values of
    :func:`_block_means` of the whole stream: each group's mean from the same samples)."""

    def __init__(self, per: int) -> None:
        self.per = per
        self.rest: np.ndarray | None = None
        self.means: list[np.ndarray] = []

    def update(self, x: np.ndarray) -> None:
        if self.rest is not None and len(self.rest):
            x = np.concatenate([self.rest, x])
        self.means.append(_block_means(x, self.per))
        self.rest = x[len(x) // self.per * self.per:].copy()

    def result(self, shape: tuple[int, ...]) -> np.ndarray:
        return np.concatenate(self.means) if self.means else np.zeros((0, *shape))


class ThermalSums:
    """:func:`temperature_sensitivity` and :func:`warmup_s` of a record fed block by block:
    (dtheta_rad (n, 3) [rad], temperature_c (n,) [deg C]) in record order, then
    :meth:`result` (the same numbers as the whole-record functions)."""

    def __init__(self, period_s: float, block_s: float = 60.0) -> None:
        self.period_s = float(period_s)
        self.rate = _Means(max(1, samples_in(1.0, period_s)))
        self.temp = _Means(self.rate.per)
        self.warm = _Means(max(1, samples_in(block_s, period_s)))

    def update(self, dtheta_rad: np.ndarray, temperature_c: np.ndarray) -> None:
        dth = np.asarray(dtheta_rad, float)
        temp = np.asarray(temperature_c, float)
        ok = np.isfinite(temp)
        self.warm.update(dth / self.period_s)
        self.rate.update(dth[ok] / self.period_s)
        self.temp.update(temp[ok])

    def result(self) -> tuple[TempSensitivity, float]:
        """(temperature sensitivity, warm-up time [record s])."""
        return (_sensitivity(self.rate.result((3,)), self.temp.result(())),
                _warmup(self.warm.result((3,)), self.warm.per, self.period_s))


def needed_window_s(target_dph: float, window_s: float, white_dph: float,
                    rrw_dph: float = 0.0, flat_dph: float = 0.0) -> float:
    """Window [s] at which an estimate reaches ``target_dph`` if its white part falls as
    1 / sqrt(window), its rate-random-walk part grows as sqrt(window) and the rest (bias
    instability, floors) stays: the smallest W with white^2 W0 / W + rrw^2 W / W0 + flat^2 <=
    target^2 (inf when no window does)."""
    s2 = target_dph**2 - flat_dph**2
    a = white_dph**2 * window_s
    if s2 <= 0:
        return math.inf
    if rrw_dph <= 0:
        return a / s2
    b = rrw_dph**2 / window_s
    disc = s2 * s2 - 4.0 * a * b
    if disc < 0:
        return math.inf
    return (s2 - math.sqrt(disc)) / (2.0 * b)
