"""Disturbed seconds of a record that changes pose: each static position against its own medians.

:mod:`pipeline.nav.motion` compares every 1-s block with the whole record's medians: right for a
unit standing in one pose, wrong for one turned between poses (a turntable sequence, a unit
turned by hand), where the medians lie between the poses and no pose's seconds are quiet. Here
the static positions and the rotations between them come from
:mod:`pipeline.nav.sequence_detect`; each position's block means less that position's own
per-axis medians are joined, and the joined deviations go through the same test as a still
record's (:func:`pipeline.nav.motion.detect_motion_sums`: the fixed floors, or the record's own
1-s block noise times :data:`pipeline.nav.motion.FALSE_ALARM_NORM`, whichever is larger), so
that a unit of any grade is judged against its own noise in every pose. The blocks of the
rotations, and the block trimmed at each end of a static interval, are never still.

A record of one pose can still change attitude by less than the sequence detection's rotation
and the motion test's specific-force floor: a parked vehicle that settles or stops, a unit
bumped on its stand. :func:`attitude_steps` finds, per accelerometer axis, where the mean
specific force of the still runs (the quiet seconds between two disturbances) moves by more
than their noise allows: an axis whose still seconds are joined across such a step holds it in
its Allan variance (a second difference across the join sees the step of the gravity
projection, not the sensor's noise), the gyros do not (the Earth-rate projection moves by
15 deg/h times the tilt in radians: 0.07 deg/h for a quarter of a degree).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from pipeline.core.runlength import runs
from pipeline.core.units import MPS2_PER_UG, samples_in
from pipeline.nav.motion import (
    FALSE_ALARM_PER_BLOCK,
    MotionReport,
    block_noise,
    detect_motion_sums,
)
from pipeline.nav.noise_terms import chi2_ppf
from pipeline.nav.sequence_detect import Sequence

#: Fewest static blocks the joined test needs (that of :func:`detect_motion_sums`).
MIN_TEST_BLOCKS = 3
#: Fewest blocks an attitude of an axis analysed attitude by attitude must hold to be analysed
#: (:func:`attitude_labels`): the 10 still seconds the noise analysis takes at the least, whose
#: taus to 5 s separate white noise from the slower terms.
MIN_ATTITUDE_BLOCKS = 10


@dataclass(frozen=True)
class PoseMotion:
    """What :func:`pose_motion_sums` found over the K blocks of a record.

    pose (K,) int: index of the static position each block is in (into ``sequence.static``),
    -1 for a block of a rotation; quiet (K,) bool: in a static position and not disturbed there;
    motion: the test of the static blocks joined, each less its position's medians (its
    thresholds are the ones used; its blocks are the static ones in record order, not the
    record's); sequence: the static positions and rotations.
    """

    pose: np.ndarray
    quiet: np.ndarray
    motion: MotionReport | None
    sequence: Sequence

    @property
    def disturbed_blocks(self) -> int:
        """Blocks of the static positions called disturbed."""
        return int(np.count_nonzero((self.pose >= 0) & ~self.quiet))

    @property
    def rotation_blocks(self) -> int:
        """Blocks outside every static position (the rotations and the trimmed ends)."""
        return int(np.count_nonzero(self.pose < 0))


def pose_of_blocks(seq: Sequence, n_blocks: int, per_block: int) -> np.ndarray:
    """(K,) index of the static position of each block of ``per_block`` samples, -1 outside
    them (the static intervals start and end on block boundaries)."""
    pose = np.full(n_blocks, -1, np.int64)
    for k, iv in enumerate(seq.static):
        pose[iv.first // per_block: min(iv.end // per_block, n_blocks)] = k
    return pose


def pose_motion_sums(dtheta_sums_rad: np.ndarray, dv_sums_mps: np.ndarray, seq: Sequence, *,
                     period_s: float, block_s: float = 1.0) -> PoseMotion:
    """The disturbed and the quiet blocks of each static position of ``seq`` (module
    docstring), from the (K, 3) sums of the increments [rad], [m/s] over blocks of
    ``block_s`` [s] of samples at ``period_s`` [s], body axes."""
    per_block = samples_in(block_s, period_s)
    dth = np.asarray(dtheta_sums_rad, float)
    dv = np.asarray(dv_sums_mps, float)
    pose = pose_of_blocks(seq, len(dth), per_block)
    static = np.flatnonzero(pose >= 0)
    quiet = np.zeros(len(dth), bool)
    if static.size < MIN_TEST_BLOCKS:
        return PoseMotion(pose, quiet, None, seq)
    dev_th, dev_v = dth[static].copy(), dv[static].copy()
    first, last = runs(pose[static])
    for a, b in zip(first, last + 1, strict=True):
        dev_th[a:b] -= np.median(dev_th[a:b], axis=0)
        dev_v[a:b] -= np.median(dev_v[a:b], axis=0)
    motion = detect_motion_sums(dev_th, dev_v, period_s=period_s,
                                n_samples=static.size * per_block, block_s=block_s)
    quiet[static] = motion.quiet
    return PoseMotion(pose, quiet, motion, seq)


@dataclass(frozen=True)
class AttitudeSteps:
    """What :func:`attitude_steps` found over the K blocks of a record of one pose.

    pose (K, 3) int: per accelerometer axis (X, Y, Z), the index of the attitude each still
    block stands in (0 the first, in record order), -1 for a block not still; step_mps2 (3,):
    per axis the largest step [m/s^2] between the mean specific force of two consecutive
    attitudes (0 where the axis has one); noise_mps2 (3,): the 1-s block noise the test used
    [m/s^2].
    """

    pose: np.ndarray
    step_mps2: np.ndarray
    noise_mps2: np.ndarray

    @property
    def attitudes(self) -> tuple[int, int, int]:
        """Attitudes per accelerometer axis (1: its still seconds are of one attitude)."""
        n = self.pose.max(axis=0, initial=-1) + 1
        return (int(n[0]), int(n[1]), int(n[2]))

    def describe(self, axes: Iterable[int]) -> str:
        """``X 17 (3731 ug), Y 11 (2992 ug)``: per accelerometer axis of ``axes`` its attitudes
        and the largest step between two of them [ug]."""
        return ", ".join(f"{'XYZ'[j]} {self.attitudes[j]} "
                         f"({self.step_mps2[j] / MPS2_PER_UG:.0f} ug)" for j in axes)


def attitude_steps(dv_sums_mps: np.ndarray, still: np.ndarray, *, period_s: float,
                   block_s: float = 1.0) -> AttitudeSteps:
    """The attitudes the still blocks of a record of one pose stand in, per accelerometer axis
    (module docstring), from the (K, 3) sums of the velocity increments [m/s] over blocks of
    ``block_s`` [s] of samples at ``period_s`` [s] (body axes) and the (K,) bool ``still``.

    The still runs are taken in record order; a run starts a new attitude of an axis when its
    mean specific force differs from that of the attitude's runs so far, n blocks, by more than
    white noise allows: (f_run - f_att)^2 / (s^2 (1/k + 1/n)) beyond the chi-square quantile of
    1 degree of freedom at 1 - :data:`pipeline.nav.motion.FALSE_ALARM_PER_BLOCK` (k the run's
    blocks, s the axis's 1-s block noise, :func:`pipeline.nav.motion.block_noise` of the still
    blocks). The slower terms (bias instability, random walk) move the means too, so a step
    of a few times s / sqrt(n) over minutes is the most this can call an attitude change.
    """
    f = np.asarray(dv_sums_mps, float) / block_s
    still = np.asarray(still, bool)
    pose = np.full(f.shape, -1, np.int64)
    step = np.zeros(3)
    noise = block_noise(f[still]) if np.count_nonzero(still) >= MIN_TEST_BLOCKS else np.zeros(3)
    bound = float(chi2_ppf(1.0 - FALSE_ALARM_PER_BLOCK, 1))
    first, last = runs(still.astype(np.int64))
    spans = [(int(a), int(b)) for a, b in zip(first, last + 1, strict=True) if still[a]]
    for j in range(3):
        current, total, count = -1, 0.0, 0
        for a, b in spans:
            mean = float(f[a:b, j].mean())
            k = b - a
            if current >= 0:
                d = mean - total / count
                var = noise[j] ** 2 * (1.0 / k + 1.0 / count)
                if d * d > bound * var:
                    step[j] = max(step[j], abs(d))
                    current, total, count = current + 1, 0.0, 0
            else:
                current = 0
            total += float(f[a:b, j].sum())
            count += k
            pose[a:b, j] = current
    return AttitudeSteps(pose, step, noise)


def attitude_labels(steps: AttitudeSteps, axis: int,
                    min_blocks: int = MIN_ATTITUDE_BLOCKS) -> np.ndarray:
    """(K,) per block, the attitude accelerometer ``axis`` is analysed in (0, 1, ... in record
    order), -1 for a block left out: not still, or in an attitude of fewer than ``min_blocks``
    blocks. Such an attitude is a pause between two disturbances (a vehicle's stop with its
    engine running, 3-4 times its parked noise; a unit's 1-s rest between two bumps): too short
    to be analysed as a record of its own, it would set only the short taus of the
    combination, and it holds a state of the unit the long attitudes do not."""
    labels = steps.pose[:, axis].copy()
    counts = np.bincount(labels[labels >= 0])
    labels[(labels >= 0) & (counts[np.maximum(labels, 0)] < min_blocks)] = -1
    _, labels[labels >= 0] = np.unique(labels[labels >= 0], return_inverse=True)
    return labels


def split_axes(steps: AttitudeSteps, min_blocks: int = MIN_ATTITUDE_BLOCKS) -> tuple[int, ...]:
    """The accelerometer axes (0, 1, 2) to analyse attitude by attitude: those that stand in
    more than one attitude, one of at least ``min_blocks`` blocks (:func:`attitude_labels`)."""
    return tuple(j for j in range(3) if steps.attitudes[j] > 1
                 and np.any(attitude_labels(steps, j, min_blocks) >= 0))
