"""Time faults of a stamped sample stream (a ROS bag's IMU topic): the period and the findings.

The stamps come in the order the source stores them. :func:`examine_stamps` finds, each with
its time: stamps out of order (the samples are then sorted by a permutation of indices, and
the finding says so), duplicates (the later dropped), gaps (missing whole periods), jitter
(the spread of the steps about the period, and stamps late by over half a period whose next
is on time: no gap) and a rate that changes. The sample period is
estimated from all the steps, robustly: the mean of the steps within a quarter period of the
median step, so that no single pair of stamps, gap or duplicate sets it.

Memory: the stamps (8 bytes a sample) and, only when some are out of order, the permutation
(8 more); never the samples themselves. While examining, at most four more arrays of one
8-byte value a sample (the permutation, the steps, the whole periods, one float temporary)
and a mask, when the stamps may be sorted in place (``overwrite_input``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pipeline.core.model import Diagnostics, Fault
from pipeline.core.vocabulary import FaultKind

NS_PER_S = 1_000_000_000
#: A step below this fraction of the period is a duplicate stamp.
DUPLICATE_FRACTION = 0.25
#: Jitter is reported when the robust spread of the steps exceeds this fraction of the period.
JITTER_FRACTION = 0.01
#: Steps per window when looking for a rate that changes, and the relative change reported.
RATE_WINDOW_STEPS = 1000
RATE_CHANGE_FRACTION = 0.02


@dataclass(frozen=True)
class TimeFindings:
    """The kept samples in time order, the period and what was found.

    Attributes:
        period_s: the estimated sample period [s].
        stamps_ns: (N,) int64 stamps of the kept samples, increasing [ns].
        order: (N,) int64 index (in stored order) of each kept sample, or None when the
            stored order is already the time order and nothing was dropped.
        sequence: (N,) int64 sample numbers, 0 at the first, advanced over gaps.
        faults: the findings, in time order of their stamps.
        fault_stamps_ns: (len(faults),) stamp of the sample each finding is stamped at.
        duplicates_dropped, gaps, samples_missing: the counters of the ``ingest`` record.
    """

    period_s: float
    stamps_ns: np.ndarray
    order: np.ndarray | None
    sequence: np.ndarray
    faults: list[Fault] = field(default_factory=list)
    fault_stamps_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    duplicates_dropped: int = 0
    gaps: int = 0
    samples_missing: int = 0

    @property
    def n_samples(self) -> int:
        return int(self.stamps_ns.size)

    def diagnostics(self, messages_read: int) -> Diagnostics:
        """The :class:`Diagnostics` of the stream (frames = messages of the topic)."""
        return Diagnostics(frames_read=messages_read, frames_valid=self.n_samples,
                           gaps=self.gaps, samples_missing=self.samples_missing,
                           duplicates_dropped=self.duplicates_dropped,
                           faults=list(self.faults))


def robust_period_s(steps_ns: np.ndarray) -> float:
    """The mean of the positive steps within a quarter of the median positive step [s] (the
    median itself when none is that near).

    Memory: no copy of the steps when all are positive, and their distances to the median in
    one float array, in place (an 8 h record at 400 Hz has 11.5 M steps; benchmarks/scale.py).

    Raises:
        ValueError: no positive time step.
    """
    positive = steps_ns if steps_ns.size and steps_ns.min() > 0 else steps_ns[steps_ns > 0]
    if positive.size == 0:
        raise ValueError("no positive time step")
    median = float(np.median(positive))
    dist = positive.astype(np.float64)
    dist -= median
    np.abs(dist, out=dist)
    near_mask = dist <= 0.25 * median
    del dist
    near = positive[near_mask]
    del near_mask
    # (none near: an even count of steps far apart, whose median is between them)
    return (float(near.mean()) if near.size else median) / NS_PER_S


def _s(stamp_ns: int | np.integer) -> str:
    return f"{int(stamp_ns) / NS_PER_S:.6f} s"


def examine_stamps(stamps_ns: np.ndarray, *, name: str = "source",
                   overwrite_input: bool = False) -> TimeFindings:
    """Sort, de-duplicate and examine the stamps ``stamps_ns`` (int64 ns, stored order).

    Args:
        stamps_ns: the stamps in stored order [ns].
        name: the source, for the error message.
        overwrite_input: sort an int64 ``stamps_ns`` in place when it is out of order (it then
            becomes the findings' ``stamps_ns``, without a sorted copy beside it: a caller
            that needs the stored order no more saves 8 bytes a sample at the peak).

    Raises:
        ValueError: fewer than two distinct stamps (no period to estimate).
    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    found: list[tuple[int, Fault]] = []
    order: np.ndarray | None = None
    back = np.flatnonzero(np.diff(stamps) < 0)
    if back.size:
        first_back = int(stamps[back[0] + 1])
        order = np.argsort(stamps, kind="stable")
        if overwrite_input:  # the sorted values are those of stamps[order]
            stamps.sort()
        else:
            stamps = stamps[order]
        found.append((first_back, Fault(
            FaultKind.OUT_OF_ORDER,
            f"{back.size} stamp(s) earlier than the one before, the first at "
            f"{_s(first_back)}; the samples were sorted by their stamps",
            count=int(back.size))))
    steps = np.diff(stamps)
    try:
        period_s = robust_period_s(steps)
    except ValueError:
        raise ValueError(f"{name}: fewer than two distinct stamps: no sample period") from None
    period_ns = period_s * NS_PER_S
    dup = np.flatnonzero(steps < DUPLICATE_FRACTION * period_ns) + 1
    if dup.size:
        keep = np.ones(stamps.size, dtype=bool)
        keep[dup] = False
        found += [(int(stamps[k]), Fault(
            FaultKind.DUPLICATE,
            f"duplicate stamp at {_s(stamps[k])} (within {DUPLICATE_FRACTION:g} period of the "
            "one before); the later dropped")) for k in dup.tolist()]
        order = (np.arange(stamps.size) if order is None else order)[keep]
        stamps = stamps[keep]
        steps = np.diff(stamps)
    whole = _whole_periods(steps, period_ns)
    late = _late_stamps(steps, whole, period_ns)
    if late.size:
        whole[late] -= 1
        found.append((int(stamps[late[0] + 1]), Fault(
            FaultKind.JITTER,
            f"{late.size} stamp(s) late by over half a period and the next on time, the first "
            f"at {_s(stamps[late[0] + 1])} ({(steps[late[0]] - period_ns) / 1e3:.1f} us late); "
            "no sample missing there", count=int(late.size))))
    found += _jitter(stamps, steps, whole, period_ns)
    found += _rate_changes(stamps, steps, period_ns)
    del steps
    sequence = np.empty(whole.size + 1, dtype=np.int64)  # 0, then the running sum, in place
    sequence[0] = 0
    np.cumsum(whole, out=sequence[1:])
    gaps = np.flatnonzero(whole > 1)
    found += [(int(stamps[k + 1]), Fault(
        FaultKind.GAP,
        f"{int(whole[k]) - 1} sample(s) missing before {_s(stamps[k + 1])}",
        seq_first=int(sequence[k]) + 1, seq_last=int(sequence[k + 1]) - 1,
        count=int(whole[k]) - 1)) for k in gaps.tolist()]
    found.sort(key=lambda x: x[0])
    return TimeFindings(
        period_s=period_s,
        stamps_ns=stamps,
        order=order,
        sequence=sequence,
        faults=[f for _, f in found],
        fault_stamps_ns=np.array([t for t, _ in found], dtype=np.int64),
        duplicates_dropped=int(dup.size),
        gaps=int(gaps.size),
        samples_missing=int((whole[gaps] - 1).sum()),
    )


def _whole_periods(steps: np.ndarray, period_ns: float) -> np.ndarray:
    """Each step in whole periods, at least 1 (int64; one float temporary)."""
    q = steps / period_ns
    np.rint(q, out=q)
    whole = q.astype(np.int64)
    del q
    np.maximum(whole, 1, out=whole)
    return whole


def _late_stamps(steps: np.ndarray, whole: np.ndarray, period_ns: float) -> np.ndarray:
    """Indices k of steps that look like a gap but are a late stamp: the step after is short
    and the two together span one period fewer than counted (a sample stamped late, not a
    sample missing). Only the steps counted as gaps are looked at."""
    if steps.size < 2:
        return np.zeros(0, np.int64)
    k = np.flatnonzero(whole[:-1] > 1)
    pair = np.rint((steps[k] + steps[k + 1]) / period_ns).astype(np.int64)
    return k[pair == whole[k] + whole[k + 1] - 1]


def _jitter(stamps: np.ndarray, steps: np.ndarray, whole: np.ndarray, period_ns: float
            ) -> list[tuple[int, Fault]]:
    """One finding when the steps of one period spread more than :data:`JITTER_FRACTION` of
    it (robust spread: 1.4826 median absolute deviation), stamped at the largest deviation.
    The deviations are worked on in place (one float array at a time)."""
    one = whole == 1
    dev = (steps if bool(one.all()) else steps[one]).astype(np.float64)
    del one
    n_one = dev.size
    if n_one < 2:
        return []
    dev -= period_ns
    dev -= float(np.median(dev, overwrite_input=True))  # (the order of dev is not needed)
    np.abs(dev, out=dev)
    spread = 1.4826 * float(np.median(dev, overwrite_input=True))
    del dev
    if spread <= JITTER_FRACTION * period_ns:
        return []
    err_ns = whole * period_ns  # then each step's error, in place
    np.subtract(steps, err_ns, out=err_ns)
    hi, lo = int(np.argmax(err_ns)), int(np.argmin(err_ns))
    # the first largest |error|, as argmax(|err|) would give it
    k = hi if (err_ns[hi] > -err_ns[lo] or (err_ns[hi] == -err_ns[lo] and hi < lo)) else lo
    err_k = float(err_ns[k])
    del err_ns
    return [(int(stamps[k + 1]), Fault(
        FaultKind.JITTER,
        f"stamps jitter: spread {spread / 1e3:.1f} us ({spread / period_ns:.1%} of the period "
        f"{period_ns / 1e3:.1f} us), largest step error {err_k / 1e3:.1f} us at "
        f"{_s(stamps[k + 1])}",
        count=int(n_one)))]


def _rate_changes(stamps: np.ndarray, steps: np.ndarray, period_ns: float
                  ) -> list[tuple[int, Fault]]:
    """A finding where the median step of a window of :data:`RATE_WINDOW_STEPS` departs from
    that of the window before by more than :data:`RATE_CHANGE_FRACTION` (and from the period)."""
    n_win = steps.size // RATE_WINDOW_STEPS
    if n_win < 2:
        return []
    medians = np.median(
        steps[:n_win * RATE_WINDOW_STEPS].reshape(n_win, RATE_WINDOW_STEPS), axis=1)
    rel = np.abs(np.diff(medians)) / np.minimum(medians[1:], medians[:-1])
    out = []
    for w in np.flatnonzero(rel > RATE_CHANGE_FRACTION).tolist():
        k = (w + 1) * RATE_WINDOW_STEPS
        out.append((int(stamps[k]), Fault(
            FaultKind.RATE_CHANGE,
            f"the rate changes from {NS_PER_S / medians[w]:.6g} Hz to "
            f"{NS_PER_S / medians[w + 1]:.6g} Hz near {_s(stamps[k])} (the period used: "
            f"{period_ns / 1e3:.1f} us)")))
    return out


class Timing(Protocol):
    """What a source's period and sample count are read from: its stamps' findings, its
    frame plan, its text export, or the source it wraps."""

    @property
    def period_s(self) -> float: ...

    @property
    def n_samples(self) -> int: ...


class TimedSamples:
    """The period [s] and the sample count of a source (a
    :class:`pipeline.ingest.dump.DumpSamples`): those of its :attr:`timing`."""

    @property
    def timing(self) -> Timing:
        """What the source found of its time."""
        raise NotImplementedError

    @property
    def period_s(self) -> float:
        return self.timing.period_s

    @property
    def n_samples(self) -> int:
        return self.timing.n_samples
