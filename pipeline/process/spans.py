"""Which samples of a record to calibrate on: gaps (fill, span, refuse) and motion.

A stationary unit's record may have lost samples (gaps of the unit's sequence counter) and
disturbed seconds (gusts, people, a unit that was moved). This module decides what the process
stage uses and says why, in notes meant for the user. Conventions: :mod:`pipeline`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.core import timing
from pipeline.nav.motion import MotionReport, detect_motion_sums

#: A disturbed record counts as "moved" (refused without --allow-motion) when fewer than this
#: share of its 1-s blocks are quiet, or its attitude differs between quiet spans by more than
#: MOVED_TILT_DEG (tilt) or its net rotation exceeds MOVED_ROTATION_DEG.
MOVED_QUIET_FRACTION = 0.5
MOVED_TILT_DEG = 0.5
MOVED_ROTATION_DEG = 1.0


@dataclass(frozen=True)
class SpanChoice:
    """Which samples of the archive were used: [first, end) indices, filled samples, notes."""

    first: int
    end: int
    filled_samples: int
    notes: list[str]


@timing.timed("span/motion")
def assess_motion_sums(dtheta_sums_rad: np.ndarray, dv_sums_mps: np.ndarray, *,
                       period_s: float, n_samples: int) -> tuple[MotionReport, str | None]:
    """The motion report of a record of ``n_samples`` from the (K, 3) sums of its increments
    over each second (read block by block) and, if the unit *moved*, why (:func:`moved`).

    Disturbed-but-stationary (short bursts, the attitude comes back) is not "moved": the
    estimators then use the quiet spans."""
    report = detect_motion_sums(dtheta_sums_rad, dv_sums_mps, period_s=period_s,
                                n_samples=n_samples)
    return report, moved(report, dtheta_sums_rad, dv_sums_mps)


def moved(report: MotionReport, rate: np.ndarray, force: np.ndarray) -> str | None:
    """Why the unit *moved*, from the (K, 3) sums of dtheta [rad] and dv [m/s] over each block
    of ``report``, else None. Moved means: under half of the seconds quiet, a tilt difference
    of more than MOVED_TILT_DEG between quiet spans, or a net rotation of more than
    MOVED_ROTATION_DEG beyond Earth rate and bias over the record."""
    if report.quiet_fraction < MOVED_QUIET_FRACTION:
        return (
            f"only {100 * report.quiet_fraction:.0f} % of the 1-s blocks are quiet "
            f"(rate within {report.rate_threshold_dph:g} deg/h and specific force within "
            f"{report.force_threshold_ug:g} ug of the record's medians)"
        )
    quiet_force = force[report.quiet]
    ref = np.median(quiet_force, axis=0)
    cosang = quiet_force @ ref / (np.linalg.norm(quiet_force, axis=1) * np.linalg.norm(ref))
    tilt_deg = float(np.degrees(np.arccos(np.clip(cosang.min(), -1.0, 1.0))))
    if tilt_deg > MOVED_TILT_DEG:
        return (
            f"the specific force direction changed by {tilt_deg:.2f} deg between quiet "
            f"seconds (more than {MOVED_TILT_DEG} deg): the unit was tilted or moved"
        )
    net = (rate - np.median(rate[report.quiet], axis=0)).sum(axis=0)
    rot_deg = float(np.degrees(np.linalg.norm(net)))
    if rot_deg > MOVED_ROTATION_DEG:
        return (
            f"the unit turned by {rot_deg:.2f} deg net over the record (more than "
            f"{MOVED_ROTATION_DEG} deg beyond Earth rate)"
        )
    return None


@timing.timed("span/motion")
def quietest_start(motion: MotionReport, align_s: float, control_s: float | None) -> int:
    """Block index where alignment + control should start: 0 when those first seconds are
    quiet, else the earliest start of the quietest window of that length (control over the
    whole record: 0)."""
    if control_s is None:
        return 0
    need = int(math.ceil((align_s + control_s) / motion.block_s))
    quiet = motion.quiet.astype(float)
    if need >= len(quiet) or quiet[:need].all():
        return 0
    share = np.convolve(quiet, np.ones(need), mode="valid")
    return int(np.argmax(share))
