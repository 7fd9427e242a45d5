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
from pipeline.core.errors import PipelineError
from pipeline.core.model import ImuRecord
from pipeline.core.runlength import runs
from pipeline.core.units import samples_in
from pipeline.core.vocabulary import IMU_DATA_TOPIC, GapPolicy
from pipeline.nav.motion import (
    FALSE_ALARM_NORM,
    MotionReport,
    block_noise,
    detect_motion,
    detect_motion_sums,
)

#: A disturbed record counts as "moved" (refused without --allow-motion) when fewer than this
#: share of its 1-s blocks are quiet, or its attitude differs between quiet spans by more than
#: MOVED_TILT_DEG (tilt) or its net rotation exceeds MOVED_ROTATION_DEG, each raised to what the
#: record's own noise reaches with probability MOVED_FALSE_ALARM (:func:`moved_thresholds_deg`).
MOVED_QUIET_FRACTION = 0.5
MOVED_TILT_DEG = 0.5
MOVED_ROTATION_DEG = 1.0
MOVED_FALSE_ALARM = 1e-3


@dataclass(frozen=True)
class SpanChoice:
    """Which samples of the archive were used: [first, end) indices, filled samples, notes."""

    first: int
    end: int
    filled_samples: int
    notes: list[str]

@timing.timed("span/motion")
def choose_span(record: ImuRecord, gaps: str, max_fill_s: float) -> tuple[ImuRecord, SpanChoice]:
    """The record to calibrate on: gaps filled, bridged or refused as ``gaps`` says.

    A gap is a jump of the unit's sequence counter by more than one. "fill" replaces each run of
    at most ``max_fill_s`` of lost samples by the mean increment of the second of samples
    around it (a stationary unit: the error is about one sample of white noise per lost sample)
    and then, like "span", keeps the longest run without remaining gaps; "refuse" raises.
    """
    if gaps not in tuple(GapPolicy):
        raise PipelineError(f"--gaps {gaps!r}: expected fill, span or refuse")
    n = len(record)
    if n == 0:
        raise PipelineError(f"{IMU_DATA_TOPIC} has no samples")
    jumps = np.diff(record.sequence)
    bad = np.flatnonzero(jumps != 1)
    notes: list[str] = []
    if bad.size == 0:
        return record, SpanChoice(0, n, 0, notes)
    missing = jumps[bad] - 1
    if np.any(jumps[bad] < 1):
        i = int(bad[np.argmax(jumps[bad] < 1)])
        raise PipelineError(
            f"{IMU_DATA_TOPIC}: sequence not increasing at sample {i + 1} "
            f"({record.sequence[i]} then {record.sequence[i + 1]}); re-ingest the dump"
        )
    if gaps == GapPolicy.REFUSE:
        i = int(bad[0])
        raise PipelineError(
            f"{IMU_DATA_TOPIC}: {len(bad)} gap(s), first after sequence {record.sequence[i]} "
            f"({int(missing[0])} samples lost at {record.record_time_s[i]:.2f} s); "
            "use --gaps span or --gaps fill to go on"
        )
    max_fill = int(math.floor(max_fill_s * record.rate_hz + 1e-9))
    fillable = (missing <= max_fill) if gaps == GapPolicy.FILL else np.zeros(len(bad), bool)
    if np.any(fillable):
        record = _fill_gaps(record, bad[fillable], missing[fillable])
        filled = int(missing[fillable].sum())
        notes.append(
            f"filled {filled} lost sample(s) in {int(fillable.sum())} gap(s) of at most "
            f"{max_fill_s:g} s with the mean increment of the surrounding second"
        )
    else:
        filled = 0
    # clean spans: runs of consecutive sequence numbers (sequence - index constant)
    starts, last = runs(record.sequence - np.arange(len(record)))
    if starts.size == 1:
        return record, SpanChoice(0, len(record), filled, notes)
    ends = last + 1
    k = int(np.argmax(ends - starts))
    first, end = int(starts[k]), int(ends[k])
    t = record.record_time_s
    notes.append(
        f"{starts.size - 1} gap(s) not filled; using the longest clean span, samples "
        f"{first}..{end} "
        f"({t[first] - record.period_s:.2f}..{t[end - 1]:.2f} s of record time)"
    )
    return record.slice(slice(first, end)), SpanChoice(first, end, filled, notes)

def _fill_gaps(record: ImuRecord, after: np.ndarray, missing: np.ndarray) -> ImuRecord:
    """Insert ``missing[i]`` samples after index ``after[i]``: mean increments of one second."""
    per_s = max(1, samples_in(1.0, record.period_s))  # as recordsource._fill_values
    n = len(record)
    count = np.ones(n, dtype=np.int64)
    count[after] += missing
    src = np.repeat(np.arange(n), count)  # the index each output row comes from
    new_pos = np.cumsum(count) - count  # output index of each original sample
    is_new = np.ones(len(src), bool)
    is_new[new_pos] = False
    seq = np.repeat(record.sequence, count) + (np.arange(len(src)) - new_pos[src])
    time = np.repeat(record.time_s, count) + (np.arange(len(src)) - new_pos[src]) * record.period_s
    dth = record.dtheta_rad[src].copy()
    dv = record.dv_mps[src].copy()
    for i in np.flatnonzero(is_new):
        j = src[i]
        lo, hi = max(0, j - per_s // 2 + 1), min(n, j + per_s // 2 + 1)
        dth[i] = record.dtheta_rad[lo:hi].mean(axis=0)
        dv[i] = record.dv_mps[lo:hi].mean(axis=0)
    return ImuRecord(
        time_s=time,
        dtheta_rad=dth,
        dv_mps=dv,
        period_s=record.period_s,
        temperature_c=record.temperature_c[src],
        status=record.status[src],
        sequence=seq,
        extra={k: v[src] for k, v in record.extra.items()},
    )

@timing.timed("span/motion")
def assess_motion(record: ImuRecord) -> tuple[MotionReport, str | None]:
    """Detect disturbed seconds; return the report and, if the unit *moved*, why.

    Disturbed-but-stationary (short bursts, the attitude comes back) is not "moved": the
    estimators then use the quiet spans. Moved means: under half of the seconds quiet, a tilt
    difference of more than MOVED_TILT_DEG between quiet spans, or a net rotation of more than
    MOVED_ROTATION_DEG beyond Earth rate and bias over the record.
    """
    report = detect_motion(record.dtheta_rad, record.dv_mps, period_s=record.period_s)
    per = samples_in(report.block_s, record.period_s)
    k = len(report.quiet)
    return report, _moved(report, record.dtheta_rad[: k * per].reshape(k, per, 3).sum(axis=1),
                          record.dv_mps[: k * per].reshape(k, per, 3).sum(axis=1))


@timing.timed("span/motion")
def assess_motion_sums(dtheta_sums_rad: np.ndarray, dv_sums_mps: np.ndarray, *,
                       period_s: float, n_samples: int) -> tuple[MotionReport, str | None]:
    """:func:`assess_motion` from the (K, 3) sums of the increments over each second of a
    record of ``n_samples`` (read block by block: the same report and verdict)."""
    report = detect_motion_sums(dtheta_sums_rad, dv_sums_mps, period_s=period_s,
                                n_samples=n_samples)
    return report, _moved(report, dtheta_sums_rad, dv_sums_mps)


def moved_thresholds_deg(rate: np.ndarray, force: np.ndarray, quiet: np.ndarray
                         ) -> tuple[float, float]:
    """(tilt, net rotation) thresholds [deg] of the "moved" verdict for per-block sums of the
    increments (K, 3) [rad], [m/s] and the quiet blocks (K,).

    Each is the fixed floor (MOVED_TILT_DEG, MOVED_ROTATION_DEG) or what a still unit's noise
    reaches with probability MOVED_FALSE_ALARM, whichever is larger. Tilt: a quiet block's
    force direction differs from the median's by a Rayleigh angle of scale sigma_f / |f| (sigma_f
    the root-sum-square block noise over sqrt(2), conservative for the two perpendicular axes);
    the largest of K such angles exceeds s sqrt(2 ln(K / p)) with probability p at most. Net
    rotation: the sum of K block angles of root-sum-square noise sigma_r is a random walk of
    sigma_r sqrt(K); FALSE_ALARM_NORM of those is exceeded with probability 1e-4 (ARW 1
    deg/sqrt(h) alone walks 1 deg in an hour).
    """
    k = max(int(np.count_nonzero(quiet)), 1)
    f_norm = float(np.linalg.norm(np.median(force[quiet], axis=0))) if quiet.any() else 0.0
    sigma_f = float(np.linalg.norm(block_noise(force))) / np.sqrt(2.0)
    tilt_rad = sigma_f / f_norm * np.sqrt(2.0 * np.log(k / MOVED_FALSE_ALARM)) if f_norm else 0.0
    rot_rad = FALSE_ALARM_NORM * float(np.linalg.norm(block_noise(rate))) * np.sqrt(len(rate))
    return (max(MOVED_TILT_DEG, float(np.degrees(tilt_rad))),
            max(MOVED_ROTATION_DEG, float(np.degrees(rot_rad))))


def _moved(report: MotionReport, rate: np.ndarray, force: np.ndarray) -> str | None:
    """Why the unit *moved* (assess_motion's rules) from the per-block sums, else None."""
    if report.quiet_fraction < MOVED_QUIET_FRACTION:
        return (
            f"only {100 * report.quiet_fraction:.0f} % of the 1-s blocks are quiet "
            f"(rate within {report.rate_threshold_dph:g} deg/h and specific force within "
            f"{report.force_threshold_ug:g} ug of the record's medians)"
        )
    tilt_thr, rot_thr = moved_thresholds_deg(rate, force, report.quiet)
    quiet_force = force[report.quiet]
    ref = np.median(quiet_force, axis=0)
    cosang = quiet_force @ ref / (np.linalg.norm(quiet_force, axis=1) * np.linalg.norm(ref))
    tilt_deg = float(np.degrees(np.arccos(np.clip(cosang.min(), -1.0, 1.0))))
    if tilt_deg > tilt_thr:
        return (
            f"the specific force direction changed by {tilt_deg:.2f} deg between quiet "
            f"seconds (more than {tilt_thr:g} deg): the unit was tilted or moved"
        )
    net = (rate - np.median(rate[report.quiet], axis=0)).sum(axis=0)
    rot_deg = float(np.degrees(np.linalg.norm(net)))
    if rot_deg > rot_thr:
        return (
            f"the unit turned by {rot_deg:.2f} deg net over the record (more than "
            f"{rot_thr:g} deg beyond Earth rate)"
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
