"""Motion detection for a unit that should stand still: 1-s blocks against robust medians.

Each block's mean angular rate [rad/s] and mean specific force [m/s^2] (body axes) are compared
with the record's per-axis medians (robust to the disturbed minority). A block is disturbed when
the norm of its deviation vector exceeds a threshold, the larger of a fixed floor and a multiple
of the record's own 1-s block noise:

* rate floor: 7.9 deg/h (3.8e-5 rad/s, about half the Earth rate). A disturbance that moves
  the unit by more than 8 arcsec within a second is one that a 1-s block mean would confuse with
  a different Earth-rate projection; real disturbances (gusts, people on a parked vehicle) reach
  100-1000 deg/h, and a FOG's 1-s block noise is ~0.6 deg/h per axis (ARW 0.01 deg/sqrt(h)) or
  ~1 deg/h as a norm, so the floor is > 7 sigma of such a unit's noise. A tilt change (the
  PSINS record's 0.1 deg) is caught here, while it happens: 0.1 deg in a few seconds is > 100
  deg/h.
* specific-force floor: 5000 ug (0.049 m/s^2): a unit being moved or carried, or a tilt step of
  0.29 deg. It stays above the accelerometer quantum of real units' 1-s sums (PSINS record: 500
  ug per block, deviations of 2-4 quanta are common at rest) and above the slow settling of a
  parked vehicle (~1000 ug over minutes); a 1-s block of VRW 0.03 m/s/sqrt(h) is 51 ug per axis.
* noise-relative: :data:`FALSE_ALARM_NORM` times the noisiest axis's 1-s block noise, so that a
  still unit of any grade has at most :data:`FALSE_ALARM_PER_BLOCK` of its seconds called
  disturbed (a tactical unit's 1-s rate noise is ~6 deg/h per axis, a MEMS unit's 20-60). The
  block noise is estimated from the record itself, robustly (:func:`block_noise`: the
  quietest half-minute's), so that neither slow drift nor the disturbances it is to find raise
  it. The sensitivity left is the threshold itself (``rate_threshold_dph``,
  ``force_threshold_ug``): a motion whose 1-s mean rate stays below it is not seen.

``noise_sigmas`` (optional) raises either threshold further to that many times the robust spread
of the deviation norm (1.4826 x its median absolute deviation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core.errors import PipelineError
from pipeline.core.runlength import runs
from pipeline.core.units import DPH_PER_RADPS, MPS2_PER_UG, samples_in
from pipeline.nav.noise_terms import chi2_ppf

#: Fixed floors of the thresholds (module docstring).
RATE_FLOOR_DPH = 7.9
FORCE_FLOOR_UG = 5000.0
#: Share of a still unit's 1-s blocks that may be called disturbed by noise alone.
FALSE_ALARM_PER_BLOCK = 1e-4
#: The deviation norm's threshold in units of the root-sum-square block noise: the chi
#: distribution of 3 degrees of freedom exceeds sqrt(chi2_3.ppf(1 - 1e-4)) = 4.594 with
#: probability 1e-4 (isotropic noise; an axis that dominates exceeds it less often).
FALSE_ALARM_NORM = 4.594
#: Blocks per window of the noise estimate (:func:`block_noise`): long enough for a stable
#: estimate, short enough that a real record has a quiet one.
NOISE_WINDOW_BLOCKS = 32


@dataclass(frozen=True)
class MotionReport:
    """Result of :func:`detect_motion`.

    block_s: block length [s]; block_start_s (K,) record time of each block start [s];
    quiet (K,) bool; rate_dev_dph (K,) norm of the block-mean rate's deviation from the median
    [deg/h]; force_dev_ug (K,) the same for the specific force [ug]; rate_threshold_dph,
    force_threshold_ug: the thresholds used;
    spans_s: list of (start_s, end_s) quiet spans in record time, longest first is not implied
    (chronological); quiet_fraction: share of quiet blocks.
    """

    block_s: float
    block_start_s: np.ndarray
    quiet: np.ndarray
    rate_dev_dph: np.ndarray
    force_dev_ug: np.ndarray
    rate_threshold_dph: float
    force_threshold_ug: float
    spans_s: list[tuple[float, float]]

    @property
    def quiet_fraction(self) -> float:
        return float(np.mean(self.quiet)) if len(self.quiet) else 0.0

    @property
    def moved(self) -> bool:
        """True when any block is disturbed."""
        return bool(np.any(~self.quiet))

    def longest_span_s(self) -> tuple[float, float]:
        """The longest quiet span (start_s, end_s); (0, 0) when there is none."""
        if not self.spans_s:
            return (0.0, 0.0)
        return max(self.spans_s, key=lambda s: s[1] - s[0])


def block_noise(block_means: np.ndarray) -> np.ndarray:
    """Robust per-axis noise of the 1-s block means (K, 3), in their unit: the unit's own noise,
    not its surroundings'.

    The record is cut into windows of :data:`NOISE_WINDOW_BLOCKS` blocks; in each, the noise of
    an axis is the standard deviation of the differences of consecutive block means over
    sqrt(2) (slow drift adds nothing to a difference). The quietest window (the smallest
    noise of its noisiest axis) gives the estimate, divided by the median of the smallest of
    that many chi-distributed window estimates of a still unit, so that a still unit's
    estimate is unbiased while gusts, people and a disturbed majority of the windows do not
    raise it. A record shorter than two windows is one window. Zeros for fewer than 3 blocks.
    """
    x = np.asarray(block_means, float)
    k = len(x)
    if k < 3:
        return np.zeros(x.shape[1:])
    n_windows = max(k // NOISE_WINDOW_BLOCKS, 1)
    width = k // n_windows
    windows = x[: n_windows * width].reshape(n_windows, width, -1)
    sigma = np.diff(windows, axis=1).std(axis=1, ddof=1) / np.sqrt(2.0)
    quietest = sigma[int(np.argmin(sigma.max(axis=1)))]
    # chi-square degrees of freedom of a window's variance: the differences of white noise are
    # correlated (-1/2 at lag 1), which makes the variance estimate 1.5 times as variable
    dof = (width - 2) / 1.5
    q = 1.0 - 0.5 ** (1.0 / n_windows)  # median of the smallest of n_windows
    return quietest / np.sqrt(chi2_ppf(q, dof) / dof)


def noise_threshold(block_means: np.ndarray) -> float:
    """The deviation-norm threshold that a still unit's blocks exceed with probability at most
    :data:`FALSE_ALARM_PER_BLOCK` (block means (K, 3), their unit): FALSE_ALARM_NORM times the
    noisiest axis's block noise (the norm squared is at most that axis's variance times a
    chi-square of 3 degrees of freedom)."""
    return FALSE_ALARM_NORM * float(np.max(block_noise(block_means), initial=0.0))


def _block_means(x: np.ndarray, per_block: int) -> np.ndarray:
    k = x.shape[0] // per_block
    return x[: k * per_block].reshape(k, per_block, x.shape[1]).sum(axis=1)


def quiet_spans(quiet: np.ndarray, block_s: float, min_blocks: int = 1) -> list[tuple[float,
                                                                                      float]]:
    """Chronological (start_s, end_s) runs of True blocks at least ``min_blocks`` long."""
    q = np.asarray(quiet, bool)
    first, last = runs(q)
    true = q[first]
    return [(s * block_s, e * block_s) for s, e in zip(first[true], last[true] + 1, strict=True)
            if e - s >= min_blocks]


def detect_motion(dtheta_rad: np.ndarray, dv_mps: np.ndarray, *, period_s: float,
                  block_s: float = 1.0, rate_threshold_dph: float = RATE_FLOOR_DPH,
                  force_threshold_ug: float = FORCE_FLOOR_UG, noise_sigmas: float | None = None,
                  pad_blocks: int = 0) -> MotionReport:
    """Find disturbed 1-s blocks and the quiet spans of a record (body-axis increments).

    ``pad_blocks`` also marks that many blocks on either side of a disturbed one as disturbed
    (the settling of a disturbance). Raises PipelineError for fewer than 3 blocks.
    """
    per_block = samples_in(block_s, period_s)
    n_blocks = len(dtheta_rad) // max(per_block, 1)
    if per_block < 1 or n_blocks < 3:
        raise PipelineError(
            f"motion detection: expected at least 3 blocks of {block_s} s, got {len(dtheta_rad)}"
            f" samples at {period_s} s")
    return detect_motion_sums(_block_means(np.asarray(dtheta_rad, float), per_block),
                              _block_means(np.asarray(dv_mps, float), per_block),
                              period_s=period_s, n_samples=len(dtheta_rad), block_s=block_s,
                              rate_threshold_dph=rate_threshold_dph,
                              force_threshold_ug=force_threshold_ug, noise_sigmas=noise_sigmas,
                              pad_blocks=pad_blocks)


def detect_motion_sums(dtheta_sums_rad: np.ndarray, dv_sums_mps: np.ndarray, *,
                       period_s: float, n_samples: int, block_s: float = 1.0,
                       rate_threshold_dph: float = RATE_FLOOR_DPH,
                       force_threshold_ug: float = FORCE_FLOOR_UG,
                       noise_sigmas: float | None = None,
                       pad_blocks: int = 0) -> MotionReport:
    """:func:`detect_motion` from the (K, 3) sums of the increments [rad], [m/s] over each
    block of ``samples_in(block_s, period_s)`` samples (a record of ``n_samples`` read block by
    block: the same report)."""
    per_block = samples_in(block_s, period_s)
    n_blocks = len(dtheta_sums_rad)
    if per_block < 1 or n_blocks < 3:
        raise PipelineError(
            f"motion detection: expected at least 3 blocks of {block_s} s, got {n_samples}"
            f" samples at {period_s} s")
    dur = per_block * period_s
    rate = np.asarray(dtheta_sums_rad, float) / dur * DPH_PER_RADPS
    force = np.asarray(dv_sums_mps, float) / dur / MPS2_PER_UG
    rate_dev = np.linalg.norm(rate - np.median(rate, axis=0), axis=1)
    force_dev = np.linalg.norm(force - np.median(force, axis=0), axis=1)
    rate_thr = max(float(rate_threshold_dph), noise_threshold(rate))
    force_thr = max(float(force_threshold_ug), noise_threshold(force))
    if noise_sigmas is not None:
        rate_thr = max(rate_thr, noise_sigmas * 1.4826 * float(np.median(rate_dev)))
        force_thr = max(force_thr, noise_sigmas * 1.4826 * float(np.median(force_dev)))
    bad = (rate_dev > rate_thr) | (force_dev > force_thr)
    if pad_blocks > 0:
        kernel = np.ones(2 * pad_blocks + 1)
        bad = np.convolve(bad.astype(float), kernel, mode="same") > 0
    quiet = ~bad
    return MotionReport(
        block_s=dur,
        block_start_s=np.arange(n_blocks) * dur,
        quiet=quiet,
        rate_dev_dph=rate_dev,
        force_dev_ug=force_dev,
        rate_threshold_dph=rate_thr,
        force_threshold_ug=force_thr,
        spans_s=quiet_spans(quiet, dur),
    )
