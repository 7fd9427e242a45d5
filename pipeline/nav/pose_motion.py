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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core.runlength import runs
from pipeline.core.units import samples_in
from pipeline.nav.motion import MotionReport, detect_motion_sums
from pipeline.nav.sequence_detect import Sequence

#: Fewest static blocks the joined test needs (that of :func:`detect_motion_sums`).
MIN_TEST_BLOCKS = 3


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
