"""Motion detection for a unit that should stand still: 1-s blocks against robust medians.

Each block's mean angular rate [rad/s] and mean specific force [m/s^2] (body axes) are compared
with the record's per-axis medians (robust to the disturbed minority). A block is disturbed when
the norm of its deviation vector exceeds a threshold:

* rate: 7.9 deg/h (3.8e-5 rad/s, about half the Earth rate) by default. A disturbance that moves
  the unit by more than 8 arcsec within a second is one that a 1-s block mean would confuse with
  a different Earth-rate projection; real disturbances (gusts, people on a parked vehicle) reach
  100-1000 deg/h, and a FOG's 1-s block noise is ~0.6 deg/h per axis (ARW 0.01 deg/sqrt(h)) or
  ~1 deg/h as a norm, so 7.9 deg/h is > 7 sigma of noise. A tilt change (the PSINS record's
  0.1 deg) is caught here, while it happens: 0.1 deg in a few seconds is > 100 deg/h.
* specific force: 5000 ug (0.049 m/s^2) by default: a unit being moved or carried, or a tilt
  step of 0.29 deg. It must stay above the accelerometer quantum of real units' 1-s sums
  (PSINS record: 500 ug per block, deviations of 2-4 quanta are common at rest) and above the
  slow settling of a parked vehicle (~1000 ug over minutes); a 1-s block of VRW 0.03 m/s/sqrt(h)
  is 51 ug per axis.

``noise_sigmas`` (optional) raises either threshold to that many times the robust block noise
(1.4826 x the median absolute deviation of the deviation norm), for noisier units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core.errors import PipelineError
from pipeline.core.runlength import runs
from pipeline.core.units import DPH_PER_RADPS, MPS2_PER_UG, samples_in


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
                  block_s: float = 1.0, rate_threshold_dph: float = 7.9,
                  force_threshold_ug: float = 5000.0, noise_sigmas: float | None = None,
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
                       rate_threshold_dph: float = 7.9, force_threshold_ug: float = 5000.0,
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
    rate_thr, force_thr = float(rate_threshold_dph), float(force_threshold_ug)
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
