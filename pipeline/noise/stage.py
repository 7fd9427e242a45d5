"""The noise stage: the IEEE Std 952 analysis of one input alone, on the still seconds it finds.

``pipeline noise`` needs no site: it reads the input twice through :class:`NoiseInput` (any
form; the command opens dumps and bags through the ingest stage and archives here,
:func:`archive_input`). Pass 1 sums the increments over each 1-s block (memory: one block of the
input and 48 bytes a second) and finds the disturbed seconds with the motion detection of
:mod:`pipeline.nav.motion` and the seconds broken by a gap of the sequence counter (gaps of at
most 1 s are filled first, as the process stage fills them). Pass 2 feeds the quiet, unbroken
seconds, joined, to :class:`pipeline.nav.noise.NoiseAccumulator`: the analysis of the
certificate's noise section, which the process stage makes of the quiet samples alike.

A record that turns between poses (the sequence detection of
:mod:`pipeline.nav.sequence_detect` finds a rotation of 10 deg or more) has no seconds quiet
against its medians; its disturbed seconds are found pose by pose
(:mod:`pipeline.nav.pose_motion`), and pass 2 feeds each still span (the quiet, unbroken
seconds of one pose in a row) to its own Allan accumulator, the spans combined per tau by their
counts of terms (:mod:`pipeline.nav.allan_spans`; docs/method.md section 5b). A record of one
pose is analysed as before, bit for bit, but where its accelerometer's still runs stand in
more than one attitude (:func:`pipeline.nav.pose_motion.attitude_steps`: a vehicle that settles
or stops, a unit bumped on its stand): that axis is analysed attitude by attitude
(:func:`pipeline.nav.allan_spans.analysis_by_attitude`), since joined across the steps its
Allan variance would hold them; the summary and the page say so, with the largest step per
axis.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.core.errors import PipelineError
from pipeline.core.runlength import runs
from pipeline.core.units import MPS2_PER_UG, S_PER_NS, samples_in
from pipeline.core.vocabulary import IMU_DATA_TOPIC, SOURCE_RECORD
from pipeline.nav.allan_spans import LabelledAllan, analysis_by_attitude
from pipeline.nav.motion import MotionReport, detect_motion_sums
from pipeline.nav.noise import NoiseAnalysis
from pipeline.nav.pose_motion import (
    MIN_ATTITUDE_BLOCKS,
    AttitudeSteps,
    attitude_labels,
    attitude_steps,
    pose_motion_sums,
    split_axes,
)
from pipeline.nav.sequence_detect import Sequence, detect_sequence_sums

#: Block of the motion detection [s] (the process stage's).
BLOCK_S = 1.0
#: The fewest still seconds the analysis accepts: 2 tau <= their length gives taus up to
#: 5 s, the least that separates white noise from the rest.
MIN_SPAN_BLOCKS = 10
#: Allan deviation [rad/s, m/s^2] at or below which an axis holds no noise, only the rounding
#: of the running sum of constant increments (1e-16 .. 1e-15 in a noise-free record); the
#: quietest real units reach 1e-8 at one sample (ARW 1e-4 deg/sqrt(h) at 100 Hz).
ROUNDING_ADEV = 1e-12
#: Steps of the unit's sequence counter are compared modulo its wire width (u32).
SEQUENCE_MODULO = 1 << 32
#: Gaps of the counter up to this long are filled (:class:`_Filler`) [s].
MAX_FILL_S = 1.0


@dataclass(frozen=True)
class Chunk:
    """Consecutive samples of an input: increments (n, 3) [rad], [m/s] over ``period_s`` [s]
    each, body X right, Y forward, Z up; ``sequence`` (n,) the unit's counter."""

    dtheta_rad: np.ndarray
    dv_mps: np.ndarray
    sequence: np.ndarray
    period_s: float


@dataclass(frozen=True)
class NoiseInput:
    """An input read from its start at each call of ``chunks``: its ``name`` for messages and
    the page, the ROS ``topic`` its samples are on (Kalibr's ``rostopic``)."""

    name: str
    topic: str
    chunks: Callable[[], Iterator[Chunk]]


@dataclass(frozen=True)
class StillSpan:
    """The still seconds analysed: ``used`` (K,) bool per 1-s block of ``per_block`` samples
    (quiet and not broken by a counter gap), of ``n_samples`` at ``period_s`` [s] (fillers
    counted); the motion report of the blocks tested (a record that changes pose: its static
    blocks, each less its pose's medians, :mod:`pipeline.nav.pose_motion`); ``broken_blocks``
    seconds holding a gap of the counter too long to fill; ``filled_samples`` in
    ``filled_gaps`` short gaps filled; ``spans`` the block ranges [first, end) analysed each
    alone, their Allan variances combined (:mod:`pipeline.nav.allan_spans`), in a record of
    ``poses`` static positions whose ``rotation_blocks`` are left out; no spans: a record of
    one pose, its still seconds joined, and ``steps`` the attitudes its accelerometer X, Y, Z
    still runs stand in (:func:`pipeline.nav.pose_motion.attitude_steps`; None: one each)."""

    used: np.ndarray
    per_block: int
    n_samples: int
    period_s: float
    motion: MotionReport
    broken_blocks: int
    filled_samples: int = 0
    filled_gaps: int = 0
    spans: tuple[tuple[int, int], ...] = ()
    poses: int = 1
    rotation_blocks: int = 0
    steps: AttitudeSteps | None = None

    @property
    def attitudes(self) -> tuple[int, int, int]:
        """Attitudes the accelerometer X, Y, Z still runs stand in (1: one)."""
        return (1, 1, 1) if self.steps is None else self.steps.attitudes

    @property
    def attitude_step_ug(self) -> tuple[float, float, float]:
        """Per accelerometer axis the largest step between two attitudes [ug] (0: one)."""
        if self.steps is None:
            return (0.0, 0.0, 0.0)
        step = self.steps.step_mps2 / MPS2_PER_UG
        return (float(step[0]), float(step[1]), float(step[2]))

    def split_axes(self) -> tuple[int, ...]:
        """The accelerometer axes (0, 1, 2) analysed attitude by attitude (a record of one
        pose; :func:`pipeline.nav.pose_motion.split_axes`)."""
        return () if self.steps is None or self.spans else split_axes(self.steps)

    def attitude_labels(self, axis: int) -> np.ndarray:
        """(K,) per block, the attitude accelerometer ``axis`` is analysed in, -1 for a block
        left out (:func:`pipeline.nav.pose_motion.attitude_labels`)."""
        assert self.steps is not None
        return attitude_labels(self.steps, axis)

    @property
    def used_samples(self) -> int:
        """Samples analysed."""
        return int(np.count_nonzero(self.used)) * self.per_block

    @property
    def used_s(self) -> float:
        """Seconds of record analysed [s]."""
        return self.used_samples * self.period_s

    @property
    def record_s(self) -> float:
        """The whole record's length [s]."""
        return self.n_samples * self.period_s

    def span_s(self) -> np.ndarray:
        """(S,) length of each span analysed alone [s] (empty: the still seconds joined)."""
        return np.array([(e - f) * self.per_block * self.period_s for f, e in self.spans])

    def summary(self) -> str:
        """One line: what was analysed and why the rest was left out."""
        disturbed = int(np.count_nonzero(~self.motion.quiet))
        filled = (f"; {self.filled_samples} lost sample(s) in {self.filled_gaps} gap(s) of at "
                  "most 1 s filled with the mean increment of the second before"
                  if self.filled_gaps else "")
        why = (f"disturbed: the rate beyond {self.motion.rate_threshold_dph:.3g} deg/h or the "
               f"specific force beyond {self.motion.force_threshold_ug:.4g} ug of the medians")
        if not self.spans:
            return (f"{self.used_s:.0f} s of {self.record_s:.0f} s analysed, the still seconds "
                    f"joined ({disturbed} disturbed and {self.broken_blocks} gap-broken 1-s "
                    f"blocks left out; {why}{filled}){self._attitude_note()}")
        rotations_s = self.rotation_blocks * self.per_block * self.period_s
        return (f"{self.used_s:.0f} s of {self.record_s:.0f} s analysed in {len(self.spans)} "
                f"still spans of {self.poses} poses, each alone ({rotations_s:.0f} s of "
                f"rotations, {disturbed} disturbed and {self.broken_blocks} gap-broken 1-s "
                f"blocks left out; {why} of each pose{filled})")

    def _attitude_note(self) -> str:
        """"" or a sentence naming the accelerometer axes whose still runs stand in more than
        one attitude (the joined Allan variance of each holds the steps)."""
        moved = [i for i in range(3) if self.attitudes[i] > 1]
        if not moved:
            return ""
        assert self.steps is not None
        each = self.steps.describe(moved)
        split = self.split_axes()
        alone = ", ".join("XYZ"[i] for i in split)
        joined = ", ".join("XYZ"[i] for i in moved if i not in split)
        short = ", ".join(
            f"{'XYZ'[j]} {np.count_nonzero(self.used & (self.attitude_labels(j) < 0)):.0f} s"
            for j in split) if split else ""
        how = (f"; {alone}: each attitude's still seconds analysed alone, combined per tau (so "
               "the axis's Allan variance holds the sensor's noise, not the steps, and ends at "
               f"its longest attitude's taus; the still seconds of attitudes under "
               f"{MIN_ATTITUDE_BLOCKS} s left out: {short})" if split else "")
        how += (f"; {joined}: no attitude of {MIN_ATTITUDE_BLOCKS} s, joined across them (its "
                "Allan variance holds the steps as well as the sensor's noise)" if joined else "")
        return (f". The accelerometer's still runs stand in more than one attitude, per axis "
                f"the attitudes and the largest step of the mean specific force between two: "
                f"{each}{how}")

    def spans_used(self) -> str:
        """The page's "still spans used": which seconds went into the fit, and how."""
        if not self.spans:
            return ("one: the record stands in one pose; its still seconds joined, one Allan "
                    "variance, one fit; Kalibr's values are that fit's worst axis"
                    f"{self._attitude_note()}")
        lengths = np.sort(self.span_s())
        shared_s = (lengths[-2] if len(lengths) > 1 else lengths[-1]) / 2.0
        return (f"{len(self.spans)} spans of {self.poses} poses, {lengths[0]:.0f} to "
                f"{lengths[-1]:.0f} s ({lengths.sum():.0f} s in all): the Allan variance of each "
                "span alone (never across a rotation or a disturbance), combined per tau "
                "weighted by its count of terms, and one fit to the combination; taus up to "
                f"{shared_s:.0f} s hold several spans, the longer ones the longest span's alone. "
                "Kalibr's values are this fit's worst axis: the noise densities from every "
                "span, the random walks from the longest taus")


@dataclass(frozen=True)
class NoiseResult:
    """What the stage found: the input, its rate [Hz], the span and the analysis (SI)."""

    name: str
    topic: str
    rate_hz: float
    span: StillSpan
    analysis: NoiseAnalysis


class _Filler:
    """The samples of an input with each gap of the counter of at most :data:`MAX_FILL_S`
    filled with the mean increment of the second before it, as the process stage fills them
    (a handful of samples of constant rate: the Allan variance does not see them); longer gaps
    stay, so the seconds they break are left out. Fillers take the missing counter values."""

    def __init__(self) -> None:
        self.filled_samples = 0
        self.filled_gaps = 0

    def chunks(self, source: NoiseInput) -> Iterator[Chunk]:
        tail = (np.zeros((0, 3)), np.zeros((0, 3)))
        last: int | None = None
        for c in source.chunks():
            per_second = max(samples_in(MAX_FILL_S, c.period_s), 1)
            seq = np.asarray(c.sequence, np.int64)
            prev = np.concatenate([[seq[0] - 1 if last is None else last], seq[:-1]]) \
                if len(seq) else seq
            step = (seq - prev) % SEQUENCE_MODULO
            cuts = [int(i) for i in np.flatnonzero((step > 1) & (step <= per_second + 1))]
            start = 0
            for i in [*cuts, len(seq)]:
                if i > start:
                    part = Chunk(c.dtheta_rad[start:i], c.dv_mps[start:i], seq[start:i],
                                 c.period_s)
                    yield part
                    tail = (np.concatenate([tail[0], part.dtheta_rad])[-per_second:],
                            np.concatenate([tail[1], part.dv_mps])[-per_second:])
                if i < len(seq) and len(tail[0]):
                    k = int(step[i]) - 1
                    yield Chunk(np.tile(tail[0].mean(axis=0), (k, 1)),
                                np.tile(tail[1].mean(axis=0), (k, 1)),
                                int(prev[i]) + 1 + np.arange(k, dtype=np.int64), c.period_s)
                    self.filled_samples += k
                    self.filled_gaps += 1
                start = i
            if len(seq):
                last = int(seq[-1])


class _BlockSums:
    """Pass 1: per-block sums of the increments and the blocks a counter gap breaks."""

    def __init__(self) -> None:
        self.period_s = 0.0
        self.per_block = 0
        self.n = 0
        self._dtheta: list[np.ndarray] = []
        self._dv: list[np.ndarray] = []
        self._rest = (np.zeros((0, 3)), np.zeros((0, 3)))
        self._gaps: list[np.ndarray] = []
        self._last_seq: int | None = None

    def add(self, c: Chunk) -> None:
        if self.per_block == 0:
            self.period_s = float(c.period_s)
            self.per_block = max(samples_in(BLOCK_S, self.period_s), 1)
        seq = np.asarray(c.sequence, np.int64)
        if len(seq):
            prev = np.concatenate([[seq[0] - 1 if self._last_seq is None else self._last_seq],
                                   seq[:-1]])
            self._gaps.append(self.n + np.flatnonzero((seq - prev) % SEQUENCE_MODULO != 1))
            self._last_seq = int(seq[-1])
        self.n += len(seq)
        dtheta = np.concatenate([self._rest[0], np.asarray(c.dtheta_rad, float)])
        dv = np.concatenate([self._rest[1], np.asarray(c.dv_mps, float)])
        k = len(dtheta) // self.per_block
        cut = k * self.per_block
        self._dtheta.append(dtheta[:cut].reshape(k, self.per_block, 3).sum(axis=1))
        self._dv.append(dv[:cut].reshape(k, self.per_block, 3).sum(axis=1))
        self._rest = (dtheta[cut:], dv[cut:])

    def sums(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.concatenate(self._dtheta or [np.zeros((0, 3))]),
                np.concatenate(self._dv or [np.zeros((0, 3))]))

    def broken(self, n_blocks: int) -> np.ndarray:
        """(K,) bool: the block holds a sample that follows a gap (the first block's first
        sample does not count)."""
        out = np.zeros(n_blocks, bool)
        gaps = np.concatenate(self._gaps or [np.zeros(0, np.int64)])
        at = gaps[gaps > 0] // self.per_block
        out[at[at < n_blocks]] = True
        return out


def find_still_span(source: NoiseInput) -> StillSpan:
    """Pass 1 over ``source``: its quiet 1-s blocks without a counter gap. A record that turns
    between poses (a rotation of :data:`pipeline.nav.sequence_detect.MIN_TURN_DEG` or more
    between two static intervals) is judged pose by pose and analysed in still spans
    (:func:`_pose_spans`); any other against its medians, its still seconds joined.

    Raises:
        PipelineError: fewer than 3 blocks, or fewer than :data:`MIN_SPAN_BLOCKS` still ones
            (a record that changes pose: in its longest still span).
    """
    acc = _BlockSums()
    filler = _Filler()
    for chunk in filler.chunks(source):
        acc.add(chunk)
    dtheta, dv = acc.sums()
    if acc.per_block == 0 or len(dtheta) < 3:
        raise PipelineError(f"{source.name}: {acc.n} samples: expected at least 3 s of record "
                            "for the noise analysis")
    broken = acc.broken(len(dtheta))
    seq = detect_sequence_sums(dtheta, dv, period_s=acc.period_s, per_block=acc.per_block)
    if seq.turns >= 1:
        return _pose_spans(source.name, (dtheta, dv), seq, broken, acc, filler)
    motion = detect_motion_sums(dtheta, dv, period_s=acc.period_s, n_samples=acc.n,
                                block_s=BLOCK_S)
    used = motion.quiet & ~broken
    if np.count_nonzero(used) < MIN_SPAN_BLOCKS:
        raise PipelineError(
            f"{source.name}: {int(np.count_nonzero(used))} still, gap-free seconds of "
            f"{len(dtheta)}: expected at least {MIN_SPAN_BLOCKS} "
            f"({int(np.count_nonzero(~motion.quiet))} disturbed, "
            f"{int(np.count_nonzero(broken))} gap-broken seconds)")
    steps = attitude_steps(dv, used, period_s=acc.period_s, block_s=acc.per_block * acc.period_s)
    return StillSpan(used=used, per_block=acc.per_block, n_samples=acc.n,
                     period_s=acc.period_s, motion=motion,
                     broken_blocks=int(np.count_nonzero(broken)),
                     filled_samples=filler.filled_samples, filled_gaps=filler.filled_gaps,
                     steps=None if steps.attitudes == (1, 1, 1) else steps)


def _pose_spans(name: str, sums: tuple[np.ndarray, np.ndarray], seq: Sequence,
                broken: np.ndarray, acc: _BlockSums, filler: _Filler) -> StillSpan:
    """The still spans of a record that changes pose: each pose's blocks against its own
    medians (:func:`pipeline.nav.pose_motion.pose_motion_sums`), the runs of quiet, gap-free
    blocks of one pose (module docstring of :mod:`pipeline.nav.allan_spans`)."""
    poses = pose_motion_sums(*sums, seq, period_s=acc.period_s, block_s=BLOCK_S)
    used = poses.quiet & ~broken
    first, last = runs(np.where(used, poses.pose, -1))
    spans = tuple((int(f), int(e)) for f, e in zip(first, last + 1, strict=True) if used[f])
    longest = max((e - f for f, e in spans), default=0)
    if poses.motion is None or longest < MIN_SPAN_BLOCKS:
        raise PipelineError(
            f"{name}: {len(seq.static)} poses, {seq.turns} rotations: the longest still, "
            f"gap-free span is {longest} s ({int(np.count_nonzero(used))} such seconds of "
            f"{len(used)} in {len(spans)} spans): expected at least {MIN_SPAN_BLOCKS} s in one "
            f"pose ({poses.disturbed_blocks} disturbed, {int(np.count_nonzero(broken))} "
            "gap-broken seconds)")
    return StillSpan(used=used, per_block=acc.per_block, n_samples=acc.n,
                     period_s=acc.period_s, motion=poses.motion,
                     broken_blocks=int(np.count_nonzero(broken)), spans=spans,
                     poses=len(seq.static), rotation_blocks=poses.rotation_blocks,
                     filled_samples=filler.filled_samples, filled_gaps=filler.filled_gaps)


def analyse_span(source: NoiseInput, span: StillSpan) -> NoiseAnalysis:
    """Pass 2: the noise analysis of the still seconds of ``source``: joined (the samples past
    the last whole second are left out), or each of its spans alone, combined; and an
    accelerometer axis that stands in several attitudes (:meth:`StillSpan.split_axes`) on its
    attitudes, each attitude's still seconds joined and analysed alone, the attitudes
    combined per tau (:func:`pipeline.nav.allan_spans.analysis_by_attitude`): its Allan
    variance then holds the sensor's noise, not the steps between attitudes."""
    seconds = LabelledAllan(span.period_s, span.per_block, _span_labels(span))
    attitudes = {j: LabelledAllan(span.period_s, span.per_block, span.attitude_labels(j))
                 for j in span.split_axes()}
    at = 0
    for chunk in _Filler().chunks(source):
        dtheta, dv = np.asarray(chunk.dtheta_rad, float), np.asarray(chunk.dv_mps, float)
        for g in (seconds, *attitudes.values()):
            g.update(at, dtheta, dv)
        at += len(dtheta)
    if attitudes:
        return analysis_by_attitude(seconds.combined(), attitudes)
    return seconds.result()


def _span_labels(span: StillSpan) -> np.ndarray:
    """(K,) per 1-s block the span it lies in (each analysed alone), or 0 for every still
    second of a record of one pose (joined); -1 for a block left out."""
    if not span.spans:
        return np.where(span.used, 0, -1)
    labels = np.full(len(span.used), -1, np.int64)
    for i, (f, e) in enumerate(span.spans):
        labels[f:e] = i
    return labels


def check_noise(name: str, analysis: NoiseAnalysis) -> None:
    """Refuse an analysis with no noise in it: every axis's Allan deviation at or below
    :data:`ROUNDING_ADEV` at every tau (a noise-free simulation, whose increments are constant
    within each still span, leaves only the rounding of the running sums: a fit of it would
    be a fit of nothing).

    Raises:
        PipelineError: no axis above the floor.
    """
    if np.all(np.sqrt(analysis.allan.avar) <= ROUNDING_ADEV):
        raise PipelineError(
            f"{name}: no noise to analyse: the Allan deviation of every axis is at most "
            f"{ROUNDING_ADEV:g} rad/s, m/s^2 at every tau (a noise-free record: its increments "
            "are constant within each still span up to rounding)")


def analyse_input(source: NoiseInput) -> NoiseResult:
    """Find the still seconds of ``source`` and analyse their noise (two passes); a record
    with no noise is refused (:func:`check_noise`)."""
    span = find_still_span(source)
    analysis = analyse_span(source, span)
    check_noise(source.name, analysis)
    return NoiseResult(name=source.name, topic=source.topic, rate_hz=1.0 / span.period_s,
                       span=span, analysis=analysis)


def archive_input(path: Path) -> NoiseInput:
    """A raw or processed archive's ``/imu/data`` as a :class:`NoiseInput` (the period from
    the session's rate, else the median log-time step; the topic of the ROS bag it was
    ingested from, else ``/imu/data``)."""
    from pipeline.archive.reader import ArchiveReader

    path = Path(path)
    reader = ArchiveReader(path)
    rate_hz = reader.session().rate_hz
    topic = reader.metadata().get(SOURCE_RECORD, {}).get("topic") or IMU_DATA_TOPIC

    def chunks() -> Iterator[Chunk]:
        period_s = 1.0 / float(rate_hz) if rate_hz else 0.0
        for block in ArchiveReader(path).iter_imu(min_samples=1 << 16):
            if not period_s:
                steps = np.diff(block["log_time_ns"])
                if steps.size == 0:
                    raise PipelineError(f"{path}: one IMU sample and no rate_hz in 'session'")
                period_s = float(np.median(steps)) * S_PER_NS
            yield Chunk(block["angular_velocity_radps"] * period_s,
                        block["linear_acceleration_mps2"] * period_s,
                        block["sequence"], period_s)

    return NoiseInput(name=path.name, topic=topic, chunks=chunks)
