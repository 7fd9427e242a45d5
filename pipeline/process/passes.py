"""The process stage's record: an archive's ``/imu/data`` read in passes, gaps filled on the fly.

:class:`ArchiveRecord` scans ``/imu/data`` once (:meth:`ArchiveRecord.scan`, block by block:
the sequence counter's gaps, non-finite samples, the per-second sums motion detection needs,
the temperature and warm-up means)
and keeps of it only what is small: the gap list, per-second sums, the first block's log times
per chunk, and a bounded cache of decoded blocks (:data:`CACHE_BYTES`). Its samples are then
read again, pass after pass, from the cache and, past it, from a spill file of the decoded
samples (:class:`Spill`, when given a directory) or from the archive.

:func:`plan_span` decides, from the gap list alone, what the tests' whole-record oracle
``choose_span`` (tests/support/oracles.py) decides from a whole record (fill short gaps with
the mean increment of the surrounding second, use the longest clean span, or refuse), with the
same notes; :class:`SpanRecord` is that span
as an :class:`pipeline.nav.blocks.ImuBlocks` whose blocks have the filled samples inserted, equal
sample for sample to the record ``choose_span`` returns (tests). Conventions: :mod:`pipeline`
(unit time, record time, increments); the record's samples are as
:func:`pipeline.archive.reader.read_imu_record` gives them.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.archive import schemas as sch
from pipeline.archive.reader import ArchiveReader
from pipeline.archive.timebase import unit_time_s
from pipeline.core import timing
from pipeline.core.errors import ArchiveError, PipelineError
from pipeline.core.fileio import DropBehind, forget_cached
from pipeline.core.sequence import SEQUENCE_MODULUS
from pipeline.core.session import Session
from pipeline.core.units import S_PER_NS, samples_in
from pipeline.core.vocabulary import IMU_DATA_TOPIC, IMU_TEMPERATURE_TOPIC, GapPolicy
from pipeline.nav.thermal import ThermalSums
from pipeline.process.spans import SpanChoice

#: Decoded samples kept in memory between passes [bytes]: 48 B per sample (dtheta and dv,
#: float64) plus 8 B of unit time, in three arrays allocated once at the size the record needs
#: (its summary's message count) up to this bound, so that they go back to the system when the
#: cache is dropped: blocks kept one by one stayed in the heap, which the viewer then grew into
#: (``pipeline run`` of 8 h at 400 Hz: the viewer's peak 680 -> 461 MB). Re-decoding
#: ``/imu/data`` (lz4 chunks) costs ~0.38 us per sample on the 2-core target machine (1 h at
#: 400 Hz, cache limited to 42 %: 0.55 s a pass), and process makes four passes after the scan;
#: 256 MiB holds 4.8 M samples (3.3 h at 400 Hz, 13 h at 100 Hz), so the paper's record (24 MB)
#: is decoded once, while an 8 h record at 400 Hz keeps its first 4.8 M samples and reads the
#: rest from the :class:`Spill` (or, without one, from the archive). Before the spill, 384 MiB
#: saved ~1.5 s at 8 h and 400 Hz but took the peak of 24 h at 100 Hz to 917 MB (the
#: traditional fit's per-second arrays grow with the record too): the margin under the 1 GB of
#: ``pipeline run`` is worth more.
CACHE_BYTES = 256 * 2**20
_BYTES_PER_SAMPLE = 56


class Spill:
    """The decoded samples past the cache, in a nameless temporary file (deleted when closed,
    also by a crash): per block its unit times [s] (n,), dtheta [rad] and dv [m/s] (n, 3),
    float64, bit for bit what a pass decoding the archive again yields.

    Why: a pass past the cache otherwise reads, decompresses and decodes ``/imu/data`` again,
    355 bytes of CDR a sample for the 56 kept. On the 2-core target machine, the 8 h record at
    400 Hz has 6.7 M samples past the cache, read in three passes. In ``pipeline run`` those
    reads took 6.1 s. One pass over them, timed alone in a slow hour, took 4.2-4.9 s from the
    archive and 0.10-0.44 s from the spill (1.9-2.7 s from the archive in a faster hour).
    Writing the spill is within the scan's noise.

    The file holds 56 bytes a sample past the cache, less than either archive the run writes
    beside it (about 140 bytes a sample each). It goes to the output's directory, not to
    ``/tmp``, which may be memory. When it cannot be written (no room, no directory), what it
    lacks is read from the archive as before.
    """

    def __init__(self, directory: Path) -> None:
        self._fh = tempfile.TemporaryFile(dir=directory)
        # kept out of the page cache as written and as read, as the archives are (DropBehind
        # says why): the passes read it from disk, 56 bytes a sample
        self._behind = DropBehind(self._fh.fileno())
        self.start: list[int] = []  # raw index of each spilled block
        self._where: list[tuple[int, int]] = []  # (file offset, samples) of each
        self.end = 0  # raw index after the last spilled sample

    def add(self, start: int, time_s: np.ndarray, dth: np.ndarray, dv: np.ndarray) -> None:
        """Append the block of raw samples ``start`` .. ``start + len(time_s)``."""
        if self._where and start != self.end:
            raise ValueError(f"spill: block at sample {start}, expected {self.end}")
        offset = self._fh.tell()
        for column in (time_s, dth, dv):
            self._fh.write(np.ascontiguousarray(column, dtype=np.float64).data)
        self.start.append(start)
        self._where.append((offset, len(time_s)))
        self.end = start + len(time_s)
        self._behind.advance(self._fh.tell())

    def block(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(time_s, dtheta_rad, dv_mps) of spilled block ``k``, as written."""
        offset, n = self._where[k]
        out = (np.empty(n), np.empty((n, 3)), np.empty((n, 3)))
        self._fh.flush()
        self._fh.seek(offset)
        for column in out:
            if self._fh.readinto(column.data.cast("B")) != column.nbytes:
                raise ArchiveError("spill file: short read (changed while in use)")
        forget_cached(self._fh.fileno(), offset, self._fh.tell() - offset)
        self._fh.seek(0, 2)  # writing goes on at the end
        return out

    def close(self) -> None:
        self._fh.close()


@dataclass
class Gaps:
    """Jumps of the sequence counter between raw samples ``after`` and ``after + 1``: the jump
    (the difference of the unwrapped counters, 1 when none), the counters and unit times
    [s] on both sides."""

    after: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    jump: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    seq_before: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    seq_after: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    time_before_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    time_after_s: np.ndarray = field(default_factory=lambda: np.zeros(0))


class Groups:
    """Sums over consecutive groups of ``per`` rows of a stream of (n, k) blocks (the same
    sums as ``x[:K per].reshape(K, per, k).sum(axis=1)`` of the whole stream)."""

    def __init__(self, per: int, k: int) -> None:
        self.per = per
        self.rest = np.zeros((0, k))
        self.sums: list[np.ndarray] = []

    def update(self, x: np.ndarray) -> None:
        if len(self.rest):
            x = np.concatenate([self.rest, x])
        g = len(x) // self.per
        if g:
            self.sums.append(x[: g * self.per].reshape(g, self.per, x.shape[1]).sum(axis=1))
        self.rest = x[g * self.per:].copy()

    def result(self) -> np.ndarray:
        return np.concatenate(self.sums) if self.sums else np.zeros((0, self.rest.shape[1]))


class ArchiveRecord:
    """The raw samples of an archive's ``/imu/data`` (module docstring): increments and unit
    times as :func:`pipeline.archive.reader.read_imu_record` gives them, read in passes."""

    def __init__(self, path: Path | str, cache_bytes: int | None = None,
                 motion_block_s: float = 1.0, *, spill_dir: Path | None = None,
                 on_block: Callable[[dict[str, np.ndarray]], None] | None = None) -> None:
        """``cache_bytes``: the cache's bound (None: :data:`CACHE_BYTES`, read at the call).
        ``spill_dir``: where the samples past the cache go for the later passes
        (:class:`Spill`; None: they are read from the archive). ``on_block``: called by the
        scan with each block of ``/imu/data`` as ``iter_imu`` gives it, before it is converted
        (a second reader of the same pass; it must not change the block)."""
        self.path = Path(path)
        self.spill_dir = spill_dir
        self.on_block = on_block
        self._spill: Spill | None = None
        self._spilling = False
        self.reader = ArchiveReader(self.path)
        self.session: Session = self.reader.session()
        self.cache_bytes = int(CACHE_BYTES if cache_bytes is None else cache_bytes)
        self.motion_block_s = float(motion_block_s)
        topics = self.reader.topics()
        self._temp: tuple[np.ndarray, np.ndarray] | None = None
        temperature = topics.get(IMU_TEMPERATURE_TOPIC)
        if temperature is not None and temperature.schema_name == sch.TEMPERATURE:
            temp = self.reader.read_topic(IMU_TEMPERATURE_TOPIC)
            t_s = unit_time_s(temp["log_time_ns"], self.session.start_utc)
            if len(t_s):
                self._temp = (t_s, np.asarray(temp["temperature"], float))
        self.scan()

    # --- the first pass ----------------------------------------------------------------------

    @timing.timed("read")
    def scan(self) -> None:
        """Read ``/imu/data`` once: gaps, non-finite samples, per-second sums, the cache."""
        period: float | None = (1.0 / float(self.session.rate_hz) if self.session.rate_hz
                                else None)
        count = self.reader.topics().get(IMU_DATA_TOPIC)  # the summary's: checked at the end
        expected = count.message_count if count is not None else 0
        cap = min(self.cache_bytes // _BYTES_PER_SAMPLE, max(expected, 0))
        self._cache_time_s = np.empty(cap)
        self._cache_dth = np.empty((cap, 3))
        self._cache_dv = np.empty((cap, 3))
        self._cache: list[tuple[int, int]] = []  # [a, b) of each cached block in the arrays
        self._block_start: list[int] = []  # raw index of each block (one per chunk)
        self._block_ns: list[int] = []  # its first log time
        gaps: dict[str, list[np.ndarray]] = {k: [] for k in Gaps.__dataclass_fields__}
        n = 0
        prev_seq: int | None = None
        self.nonfinite = 0
        self.first_nonfinite_seq = 0
        groups: Groups | None = None
        thermal: ThermalSums | None = None
        self._last_time = 0.0
        self.first_time_s = 0.0
        self._spilling = self.spill_dir is not None
        for block in self.reader.iter_imu():
            if self.on_block is not None:
                self.on_block(block)
            log_ns = block["log_time_ns"]
            if period is None:
                steps = np.diff(log_ns)
                if steps.size == 0:
                    raise ArchiveError(f"{self.path}: one IMU sample and no rate_hz in "
                                       "'session'")
                period = float(np.median(steps)) * S_PER_NS
            seq = self._unwrap(block["sequence"], prev_seq)
            jumps = np.diff(seq) if prev_seq is None else np.diff(np.concatenate(
                [[prev_seq], seq]))
            time_s = unit_time_s(log_ns, self.session.start_utc)
            bad = np.flatnonzero(jumps != 1)
            if bad.size:
                # index in this block of the sample after each jump
                k_after = bad + 1 if prev_seq is None else bad
                before_t = np.array([time_s[k - 1] if k >= 1 else self._last_time
                                     for k in k_after])
                gaps["after"].append(n + k_after - 1)
                gaps["jump"].append(jumps[bad])
                gaps["seq_before"].append(np.array([seq[k - 1] if k >= 1 else prev_seq
                                                    for k in k_after], np.int64))
                gaps["seq_after"].append(seq[k_after])
                gaps["time_before_s"].append(before_t)
                gaps["time_after_s"].append(time_s[k_after])
            dth = block["angular_velocity_radps"]
            dv = block["linear_acceleration_mps2"]
            dth *= period  # mean rates -> increments, in place (read_imu_record's products)
            dv *= period
            finite = np.isfinite(dth).all(axis=1) & np.isfinite(dv).all(axis=1)
            if not finite.all():
                if self.nonfinite == 0:
                    self.first_nonfinite_seq = int(seq[np.argmax(~finite)])
                self.nonfinite += int((~finite).sum())
            if groups is None:
                per = samples_in(self.motion_block_s, period)
                groups = Groups(max(per, 1), 6)
            groups.update(np.concatenate([dth, dv], axis=1))
            if thermal is None:
                thermal = ThermalSums(period)
            thermal.update(dth, self.temperature_c(time_s))
            self._block_start.append(n)
            self._block_ns.append(int(log_ns[0]))
            if n + len(dth) <= cap:
                self._cache_time_s[n:n + len(dth)] = time_s
                self._cache_dth[n:n + len(dth)] = dth
                self._cache_dv[n:n + len(dth)] = dv
                self._cache.append((n, n + len(dth)))
            elif self._spilling:
                self._spill_block(n, time_s, dth, dv)
            if n == 0:
                self.first_time_s = float(time_s[0])
            n += len(dth)
            prev_seq = int(seq[-1])
            self._last_time = float(time_s[-1])
        if n == 0 or period is None or groups is None:
            raise ArchiveError(f"{self.path}: {IMU_DATA_TOPIC} has no messages")
        if count is not None and count.message_count > 0 and count.message_count != n:
            raise ArchiveError(f"{self.path}: {IMU_DATA_TOPIC}: {n} messages, the summary "
                               f"counts {count.message_count}")
        self.n_samples = n
        self.period_s = period
        self.last_time_s = self._last_time
        self.cached_samples = self._cache[-1][1] if self._cache else 0
        #: Samples past the cache in the spill (the rest, when it could take them all).
        self.spilled_samples = (self._spill.end - self.cached_samples
                                if self._spill is not None else 0)
        self.gaps = Gaps(**{k: (np.concatenate(v) if v else getattr(Gaps(), k))
                            for k, v in gaps.items()})
        #: Temperature sensitivity and warm-up of the raw record (ThermalSums), for a span
        #: that is the whole raw record.
        self.thermal = thermal
        sums = groups.result()
        #: (K, 3) sums of dtheta [rad] and dv [m/s] over each motion block of the raw record.
        self.second_sums = (sums[:, :3], sums[:, 3:])

    def _spill_block(self, start: int, time_s: np.ndarray, dth: np.ndarray,
                     dv: np.ndarray) -> None:
        """Add a block past the cache to the spill, made at the first such block. On an
        OSError (no directory, no room) the spill goes and the passes read the archive."""
        assert self.spill_dir is not None  # _spilling says so
        try:
            if self._spill is None:
                self._spill = Spill(self.spill_dir)
            self._spill.add(start, time_s, dth, dv)
        except OSError:
            if self._spill is not None:
                self._spill.close()
            self._spill = None
            self._spilling = False

    @staticmethod
    def _unwrap(seq_u32: np.ndarray, prev: int | None) -> np.ndarray:
        """The unwrapped counter of a block continuing ``prev`` (pipeline.core.sequence's rule)."""
        raw = np.asarray(seq_u32).astype(np.int64)
        base = raw[:1] if prev is None else np.array([prev], np.int64)
        step = np.diff(np.concatenate([base, raw]) if prev is not None else raw) \
            % SEQUENCE_MODULUS
        step = np.where(step >= SEQUENCE_MODULUS // 2, step - SEQUENCE_MODULUS, step)
        if prev is None:
            return np.concatenate([raw[:1], raw[0] + np.cumsum(step)])
        return prev + np.cumsum(step)

    def drop_cache(self) -> None:
        """Free the cached blocks and the spill (later passes read the archive)."""
        if self._spill is not None:
            self._spill.close()
            self._spill = None
        self._cache = []
        self._cache_time_s = np.empty(0)
        self._cache_dth = np.empty((0, 3))
        self._cache_dv = np.empty((0, 3))
        self.cached_samples = 0
        self.spilled_samples = 0

    # --- the passes -------------------------------------------------------------------------

    def temperature_c(self, time_s: np.ndarray) -> np.ndarray:
        """Temperature [deg C] at unit times ``time_s`` (linear between the ``/imu/temperature``
        samples, as read_imu_record), NaN without that channel."""
        if self._temp is None:
            return np.full(len(time_s), np.nan)
        return np.interp(time_s, *self._temp)

    def timed_blocks(self, start: int = 0, stop: int | None = None
                     ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """(time_s, dtheta_rad, dv_mps) of raw samples start..stop, in blocks."""
        stop = self.n_samples if stop is None else stop
        if start >= stop:
            return
        at = 0
        for a, b in self._cache:
            at = b
            if b <= start:
                continue
            if a >= stop:
                return
            lo, hi = max(start, a), min(stop, b)
            yield self._cache_time_s[lo:hi], self._cache_dth[lo:hi], self._cache_dv[lo:hi]
        if at >= stop:
            return
        spill = self._spill
        if spill is not None and spill.end > max(start, at):
            k = int(np.searchsorted(spill.start, max(start, at), side="right")) - 1
            for j in range(k, len(spill.start)):
                a = spill.start[j]
                if a >= stop:
                    return
                t, dth, dv = spill.block(j)
                lo, hi = max(start, a) - a, min(stop, a + len(t)) - a
                yield t[lo:hi], dth[lo:hi], dv[lo:hi]
            at = spill.end
            if at >= stop:
                return
        first = max(start, at)
        k = int(np.searchsorted(self._block_start, first, side="right")) - 1
        pos = self._block_start[k]
        for block in self.reader.iter_imu(since_ns=self._block_ns[k]):
            log_ns = block["log_time_ns"]
            a = pos
            if a == self._block_start[k] and int(log_ns[0]) != self._block_ns[k]:
                # a chunk before the one asked for (overlapping in time): skip it
                continue
            b = a + len(log_ns)
            pos = b
            if b <= first:
                continue
            lo, hi = max(first, a) - a, min(stop, b) - a
            dth = block["angular_velocity_radps"][lo:hi]
            dv = block["linear_acceleration_mps2"][lo:hi]
            dth *= self.period_s
            dv *= self.period_s
            yield unit_time_s(log_ns[lo:hi], self.session.start_utc), dth, dv
            if b >= stop:
                return

    def blocks(self, start: int = 0, stop: int | None = None
               ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(dtheta_rad, dv_mps) of raw samples start..stop, in blocks."""
        for _, dth, dv in self.timed_blocks(start, stop):
            yield dth, dv

    def time_at(self, index: int) -> float:
        """Unit time [s] of raw sample ``index``."""
        for t, _, _ in self.timed_blocks(index, index + 1):
            return float(t[0])
        raise PipelineError(f"{self.path}: sample {index}: expected one of 0..{self.n_samples}")


# --- the span --------------------------------------------------------------------------------


@dataclass(frozen=True)
class SpanPlan:
    """Raw samples ``first_raw``..``end_raw`` with ``fill_missing[i]`` samples inserted after raw
    sample ``fill_after[i]`` (mean increments ``fill_dtheta_rad``, ``fill_dv_mps`` (G, 3) of
    the second around it, its temperature and unit time); ``first``..``end`` the same span in
    the indices of the filled record (SpanChoice's)."""

    first_raw: int
    end_raw: int
    fill_after: np.ndarray
    fill_missing: np.ndarray
    fill_dtheta_rad: np.ndarray
    fill_dv_mps: np.ndarray
    fill_time_s: np.ndarray


@timing.timed("span/motion")
def plan_span(record: ArchiveRecord, gaps: str, max_fill_s: float) -> tuple[SpanPlan,
                                                                            SpanChoice]:
    """The span the whole-record oracle ``choose_span`` (tests/support/oracles.py) would choose,
    from the gap list (and one short read per filled gap for its mean increments); the same
    notes and errors."""
    if gaps not in tuple(GapPolicy):
        raise PipelineError(f"gaps {gaps!r}: expected fill, span or refuse", field="gaps")
    n = record.n_samples
    g = record.gaps
    notes: list[str] = []
    empty = np.zeros(0, np.int64)
    whole = SpanPlan(0, n, empty, empty, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    if g.after.size == 0:
        return whole, SpanChoice(0, n, 0, notes)
    if np.any(g.jump < 1):
        i = int(np.argmax(g.jump < 1))
        raise PipelineError(
            f"{IMU_DATA_TOPIC}: sequence not increasing at sample {int(g.after[i]) + 1} "
            f"({g.seq_before[i]} then {g.seq_after[i]}); re-ingest the dump"
        )
    missing = g.jump - 1
    period = record.period_s
    if gaps == GapPolicy.REFUSE:
        t_rec = g.time_before_s[0] - (record.first_time_s - period)
        raise PipelineError(
            f"{IMU_DATA_TOPIC}: {len(g.after)} gap(s), first after sequence {g.seq_before[0]} "
            f"({int(missing[0])} samples lost at {t_rec:.2f} s); "
            "use --gaps span or --gaps fill to go on"
        )
    rate_hz = 1.0 / period
    max_fill = int(math.floor(max_fill_s * rate_hz + 1e-9))
    fillable = (missing <= max_fill) if gaps == GapPolicy.FILL else np.zeros(len(missing), bool)
    fill_after, fill_missing = g.after[fillable], missing[fillable]
    filled = int(fill_missing.sum())
    if fill_after.size:
        notes.append(
            f"filled {filled} lost sample(s) in {int(fillable.sum())} gap(s) of at most "
            f"{max_fill_s:g} s with the mean increment of the surrounding second"
        )
    fill_th, fill_dv, fill_t = _fill_values(record, fill_after)
    # filled index of raw sample i: i + the samples inserted after raw samples before it
    ins_before = np.concatenate([[0], np.cumsum(fill_missing)])

    def filled_index(raw: np.ndarray) -> np.ndarray:
        return raw + ins_before[np.searchsorted(fill_after, raw, side="left")]

    n_filled = n + filled
    cut = g.after[~fillable]  # clean spans end after these raw samples
    if cut.size == 0:
        plan = SpanPlan(0, n, fill_after, fill_missing, fill_th, fill_dv, fill_t)
        return plan, SpanChoice(0, n_filled, filled, notes)
    starts = np.concatenate([[0], filled_index(cut + 1)])
    ends = np.concatenate([filled_index(cut + 1), [n_filled]])
    raw_starts = np.concatenate([[0], cut + 1])
    raw_ends = np.concatenate([cut + 1, [n]])
    k = int(np.argmax(ends - starts))
    first, end = int(starts[k]), int(ends[k])
    t_first = record.first_time_s if k == 0 else float(g.time_after_s[~fillable][k - 1])
    t_last = (record.last_time_s if k == len(cut) else float(g.time_before_s[~fillable][k]))
    t0 = record.first_time_s - period
    notes.append(
        f"{starts.size - 1} gap(s) not filled; using the longest clean span, samples "
        f"{first}..{end} "
        f"({t_first - t0 - period:.2f}..{t_last - t0:.2f} s of record time)"
    )
    inside = (fill_after >= raw_starts[k]) & (fill_after < raw_ends[k] - 1)
    plan = SpanPlan(int(raw_starts[k]), int(raw_ends[k]), fill_after[inside],
                    fill_missing[inside], fill_th[inside], fill_dv[inside], fill_t[inside])
    return plan, SpanChoice(first, end, filled, notes)


def _fill_values(record: ArchiveRecord, after: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per gap after raw sample j: the mean dtheta, dv (3,) of raw samples
    max(0, j - per/2 + 1)..min(N, j + per/2 + 1) (per: samples per second) and the unit time
    of sample j; one pass over the samples the gaps need."""
    per_s = max(1, samples_in(1.0, record.period_s))
    n = record.n_samples
    th, dv, t = np.zeros((len(after), 3)), np.zeros((len(after), 3)), np.zeros(len(after))
    for i, j in enumerate(after.tolist()):
        lo, hi = max(0, j - per_s // 2 + 1), min(n, j + per_s // 2 + 1)
        parts = list(record.timed_blocks(lo, hi))
        seg_t = np.concatenate([p[0] for p in parts])
        th[i] = np.concatenate([p[1] for p in parts]).mean(axis=0)
        dv[i] = np.concatenate([p[2] for p in parts]).mean(axis=0)
        t[i] = seg_t[j - lo]
    return th, dv, t


class SpanRecord:
    """The span of :func:`plan_span` as an :class:`pipeline.nav.blocks.ImuBlocks` (gaps filled
    as the blocks go by); also its temperature and unit times (:meth:`thermal_blocks`)."""

    def __init__(self, record: ArchiveRecord, plan: SpanPlan) -> None:
        self.record, self.plan = record, plan
        self._ins_at = plan.fill_after - plan.first_raw + 1  # span-raw index of each insertion
        self._cum = np.concatenate([[0], np.cumsum(plan.fill_missing)])
        self._n = plan.end_raw - plan.first_raw + int(plan.fill_missing.sum())

    @property
    def period_s(self) -> float:
        return self.record.period_s

    @property
    def n_samples(self) -> int:
        return self._n

    def _filled(self, r: int) -> int:
        """Filled index of span-raw sample ``r`` (the samples inserted before it counted)."""
        return r + int(self._cum[np.searchsorted(self._ins_at, r, side="right")])

    def _raw_at_or_before(self, f: int) -> int:
        """The last span-raw sample whose filled index is at most ``f`` (0 if none)."""
        lo, hi = 0, self.plan.end_raw - self.plan.first_raw - 1
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if self._filled(mid) <= f:
                lo = mid
            else:
                hi = mid - 1
        return lo

    def _pieces(self, raw_lo: int, raw_hi: int
                ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """(time_s, dtheta, dv, temperature time_s) from span-raw sample raw_lo (filled index
        ``_filled(raw_lo)``) to the filled samples before span-raw sample raw_hi."""
        p = self.plan
        at = raw_lo
        ins = self._ins_at
        for t, dth, dv in self.record.timed_blocks(p.first_raw + raw_lo, p.first_raw + raw_hi):
            a, b = at, at + len(dth)
            at = b
            # insertions before raw samples a+1..b (those before raw_lo itself are not ours)
            g0 = int(np.searchsorted(ins, a, side="right"))
            g1 = int(np.searchsorted(ins, b, side="right"))
            lo = a
            for g in range(g0, g1):
                cut = int(ins[g])
                if cut > lo:
                    yield t[lo - a:cut - a], dth[lo - a:cut - a], dv[lo - a:cut - a], \
                        t[lo - a:cut - a]
                lo = cut
                yield self._fill(g)
            if b > lo:
                yield t[lo - a:], dth[lo - a:], dv[lo - a:], t[lo - a:]

    def _fill(self, g: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        p = self.plan
        m = int(p.fill_missing[g])
        return (p.fill_time_s[g] + np.arange(1, m + 1) * self.period_s,
                np.repeat(p.fill_dtheta_rad[g][None], m, 0),
                np.repeat(p.fill_dv_mps[g][None], m, 0), np.full(m, p.fill_time_s[g]))

    def _trimmed(self, start: int, stop: int | None
                 ) -> Iterator[tuple[np.ndarray, ...]]:
        b = self._n if stop is None else int(stop)
        if not 0 <= start <= b <= self._n:
            raise PipelineError(f"record: samples {start}..{b}: expected a span inside "
                                f"0..{self._n}")
        if start == b:
            return
        raw_lo = self._raw_at_or_before(start)
        raw_hi = min(self.plan.end_raw - self.plan.first_raw, self._raw_at_or_before(b - 1) + 1)
        pos = self._filled(raw_lo)
        for piece in self._pieces(raw_lo, raw_hi):
            n = len(piece[1])
            lo, hi = max(start, pos) - pos, min(b, pos + n) - pos
            pos += n
            if hi > lo:
                yield tuple(x[lo:hi] for x in piece)
            if pos >= b:
                return

    def blocks(self, start: int = 0, stop: int | None = None
               ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        for _, dth, dv, _ in self._trimmed(start, stop):
            yield dth, dv

    def thermal_blocks(self, start: int = 0, stop: int | None = None
                       ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(dtheta_rad, temperature_c) of filled samples start..stop (a filled sample takes the
        temperature of the sample before its gap, as choose_span's record)."""
        for _, dth, _, t_temp in self._trimmed(start, stop):
            yield dth, self.record.temperature_c(t_temp)

    def time_at(self, f: int) -> float:
        """Unit time [s] of filled sample ``f`` of the span."""
        for t, _, _, _ in self._trimmed(f, f + 1):
            return float(t[0])
        raise PipelineError(f"record: sample {f}: expected one of 0..{self._n}")
