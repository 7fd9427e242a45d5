"""Static positions and the rotations between them, found from a record's own increments.

A record is cut into 1-s blocks (the blocks of :mod:`pipeline.nav.motion`). A block is *still*
when

* its mean rate and mean specific force differ from both neighbouring blocks' by less than
  :data:`pipeline.nav.motion.FALSE_ALARM_NORM` times the record's own noise of such a
  difference (:func:`diff_noise`, robust to the turns) or the fixed floors of
  :mod:`pipeline.nav.motion`, whichever is larger: a turn's ramps change the rate by
  the table's acceleration times a second, and a turn about a horizontal axis the specific force
  by g times its angle; and
* its mean rate's norm exceeds the smallest still block's by less than twice the Earth rate
  plus the same noise threshold: the gyro bias and the Earth rate's projection give every
  position a rate within that of the others, and a turn at constant rate about the vertical
  (which changes neither the force nor the rate from block to block) is caught here.

Runs of at least :data:`MIN_STATIC_S` still blocks, less one block at each end (a turn may
start or stop anywhere inside the neighbouring block), are the static intervals; what lies
between two of them is a rotation, its angle the norm of the summed gyro increments (the
Earth rate over it included, so a rotation is reported from :data:`MIN_TURN_DEG` on). A record
is multi-position when at least two rotations of that size join three static intervals
(:func:`is_multiposition`); a static record with a bump (a rotation that comes back) is not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.core.errors import PipelineError
from pipeline.core.runlength import runs
from pipeline.core.units import DPH_PER_RADPS, MPS2_PER_UG, RAD_PER_DEG, samples_in
from pipeline.nav.earth import RATE_RADPS
from pipeline.nav.motion import FALSE_ALARM_NORM, FORCE_FLOOR_UG, RATE_FLOOR_DPH

#: Shortest static interval kept [s] (before trimming a block at each end).
MIN_STATIC_S = 4.0
#: Smallest net rotation between two static intervals that counts as a turn [deg].
MIN_TURN_DEG = 10.0
#: Rotations of this size that make a record multi-position.
MIN_TURNS = 2


@dataclass(frozen=True)
class Interval:
    """A part of the record, samples [first, end) and record seconds [start_s, end_s)."""

    first: int
    end: int
    start_s: float
    end_s: float


@dataclass(frozen=True)
class Sequence:
    """What :func:`detect_sequence` found: the static intervals (chronological), the rotations
    between consecutive ones (``rotations[k]`` joins ``static[k]`` and ``static[k + 1]``), each
    rotation's net angle [deg] (norm of the summed raw gyro increments) and its dominant body
    axis (0, 1, 2 = X, Y, Z), the block length [s]."""

    static: tuple[Interval, ...]
    rotations: tuple[Interval, ...]
    angle_deg: tuple[float, ...]
    axis: tuple[int, ...]
    block_s: float

    @property
    def turns(self) -> int:
        """Rotations of at least :data:`MIN_TURN_DEG`."""
        return sum(a >= MIN_TURN_DEG for a in self.angle_deg)


#: A found rotation is its commanded one when on the same dominant axis and its net angle is
#: within COMMANDED_TOL_DEG + COMMANDED_TOL_FRACTION x the commanded angle: scale errors up to
#: 1 % and cross-couplings up to 1 deg move the norm of the summed raw increments by up to
#: 1.5 % of it, and biases up to 1000 deg/h over a turn of up to 10 s by up to 2.8 deg.
COMMANDED_TOL_DEG = 3.0
COMMANDED_TOL_FRACTION = 0.02


def commanded_mismatch(seq: Sequence, commanded: tuple[tuple[int, float], ...]) -> str | None:
    """None when the rotations found are the ``commanded`` ones (body axis 0-2, signed angle
    [deg] each, in order): as many, each about the same dominant axis and of the same net angle
    within the tolerance above; else the first difference, in words (the net angle is a norm:
    the sign is not checked)."""
    if len(commanded) != len(seq.rotations):
        return (f"the record holds {len(seq.rotations)} rotations between "
                f"{len(seq.static)} static positions; {len(commanded)} were commanded")
    for k, ((axis, angle), found_axis, found_deg) in enumerate(
            zip(commanded, seq.axis, seq.angle_deg, strict=True), start=1):
        tol = COMMANDED_TOL_DEG + COMMANDED_TOL_FRACTION * abs(angle)
        if axis != found_axis or abs(abs(angle) - found_deg) > tol:
            return (f"rotation {k} turned {found_deg:.1f} deg about {'XYZ'[found_axis]}; "
                    f"commanded {'XYZ'[axis]}{angle:+g} (within {tol:.1f} deg)")
    return None


def is_multiposition(seq: Sequence) -> bool:
    """At least :data:`MIN_TURNS` rotations of :data:`MIN_TURN_DEG` or more."""
    return seq.turns >= MIN_TURNS


def _block_sums(x: np.ndarray, per: int) -> np.ndarray:
    k = len(x) // per
    return x[: k * per].reshape(k, per, 3).sum(axis=1)


def diff_noise(x: np.ndarray) -> np.ndarray:
    """(3,) robust 1 sigma of the differences of consecutive block means (K, 3) per axis: the
    lower quartile of their magnitudes over that of a normal's (0.3186 sigma). A quarter of the
    blocks at rest or turning at constant rate suffices (short dwells, long turns)."""
    d = np.abs(np.diff(x, axis=0))
    return np.quantile(d, 0.25, axis=0) / 0.3186


def still_blocks(rate_radps: np.ndarray, force_mps2: np.ndarray) -> np.ndarray:
    """(K,) True where a block is still (module docstring); block means (K, 3) [rad/s],
    [m/s^2]."""
    rate_dph = rate_radps * DPH_PER_RADPS
    force_ug = force_mps2 / MPS2_PER_UG
    rate_thr = max(RATE_FLOOR_DPH, FALSE_ALARM_NORM * float(np.max(diff_noise(rate_dph))))
    force_thr = max(FORCE_FLOOR_UG, FALSE_ALARM_NORM * float(np.max(diff_noise(force_ug))))
    still = np.ones(len(rate_dph), bool)
    for x, thr in ((rate_dph, rate_thr), (force_ug, force_thr)):
        step = np.linalg.norm(np.diff(x, axis=0), axis=1) > thr
        still[1:] &= ~step
        still[:-1] &= ~step
    norm = np.linalg.norm(rate_dph, axis=1)
    if np.any(still):
        floor = float(np.min(norm[still]))
        still &= norm <= floor + 2.0 * RATE_RADPS * DPH_PER_RADPS + rate_thr
    return still


def detect_sequence(dtheta_rad: np.ndarray, dv_mps: np.ndarray, *, period_s: float,
                    block_s: float = 1.0) -> Sequence:
    """The static intervals and rotations of a record of (N, 3) body increments.

    Raises:
        PipelineError: fewer than 3 blocks.
    """
    per = samples_in(block_s, period_s)
    dth = np.asarray(dtheta_rad, float)
    dv = np.asarray(dv_mps, float)
    if per < 1 or len(dth) // max(per, 1) < 3:
        raise PipelineError(f"sequence detection: expected at least 3 blocks of {block_s} s, "
                            f"got {len(dth)} samples at {period_s} s")
    return detect_sequence_sums(_block_sums(dth, per), _block_sums(dv, per),
                                period_s=period_s, per_block=per)


def detect_sequence_sums(dtheta_sums_rad: np.ndarray, dv_sums_mps: np.ndarray, *,
                         period_s: float, per_block: int) -> Sequence:
    """:func:`detect_sequence` from the (K, 3) sums of the increments over blocks of
    ``per_block`` samples (a record read block by block: the same sequence)."""
    dur = per_block * period_s
    sums_g = np.asarray(dtheta_sums_rad, float)
    still = still_blocks(sums_g / dur, np.asarray(dv_sums_mps, float) / dur)
    first, last = runs(still)
    min_blocks = max(3, int(math.ceil(MIN_STATIC_S / dur)))
    static = []
    for s, e in zip(first, last + 1, strict=True):
        if still[s] and e - s >= min_blocks:
            a, b = (s + 1) * per_block, (e - 1) * per_block
            static.append(Interval(a, b, a * period_s, b * period_s))
    rotations, angles, axes = [], [], []
    for left, right in zip(static[:-1], static[1:], strict=True):
        rotations.append(Interval(left.end, right.first, left.end_s, right.start_s))
        turned = sums_g[left.end // per_block:right.first // per_block].sum(axis=0)
        angles.append(float(np.linalg.norm(turned) / RAD_PER_DEG))
        axes.append(int(np.argmax(np.abs(turned))))
    return Sequence(tuple(static), tuple(rotations), tuple(angles), tuple(axes), dur)
