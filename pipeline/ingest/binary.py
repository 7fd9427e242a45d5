"""Decoder of the unit's binary frame stream (docs/formats.md §1) into an ImuRecord.

Everything is vectorised over the dump: candidate sync positions are found with numpy, the
type, version and CRC-32 of every candidate are checked in bulk (:mod:`pipeline.ingest.crc`),
and the sequence/time/status checks run on whole columns. The only Python loops run over
findings (faults), never over bytes or frames.

Rules:

* a frame is accepted only when its sync, and CRC-32 over bytes 0..47 check out; among
  CRC-valid frames the earliest wins and the next accepted one starts at or after its end;
* CRC-valid frames of another type, or of type 1 with an unknown payload version, are skipped
  by their length (52) and reported (``other_frame_type``, ``unknown_version``);
* bytes between accepted frames are reported: before the first frame ``garbage``, between two
  frames ``resync`` (the decoder searched for the next sync), after the last one ``truncated``
  (shorter than a frame) or ``garbage``; every candidate inside them whose sync, type and
  version look right but whose CRC fails is a ``crc_error`` (a corrupted frame);
* on the inertial frames, in file order: sequence numbers are unwrapped past 2^32 (the one
  rule of :mod:`pipeline.sequence`); an exact
  byte-for-byte repeat of an earlier frame is dropped (``duplicate``); a different frame that
  repeats an earlier sequence number is dropped too (``duplicate``, message says "different
  content"; the first one is kept); a frame whose sequence goes backwards past the newest one
  is dropped (``time_jump``, "out of order"); a jump of the counter is a ``gap`` (samples
  missing); a unit-time step that disagrees with the sequence step by more than
  ``time_tolerance`` periods is a ``time_jump`` (the sample is kept); NaN/inf values are
  ``bad_value`` (dropped); cleared valid bits ``invalid_status`` and bit 8 ``bit_failed`` (kept,
  the status word goes to the archive).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from pipeline.dumpformat import (
    CRC_SPAN,
    FRAME_DTYPE,
    FRAME_SIZE,
    FRAME_TYPE_INERTIAL,
    PAYLOAD_VERSION,
    TEMPERATURE_LSB_C,
)
from pipeline.errors import DumpFormatError
from pipeline.ingest.crc import crc32_rows
from pipeline.model import Diagnostics, Fault, ImuRecord
from pipeline.runlength import runs
from pipeline.sequence import SEQUENCE_MODULUS, sequence_after, unwrap_sequence
from pipeline.units import S_PER_US
from pipeline.vocabulary import STATUS_ALL_VALID, STATUS_BIT_FAILED, SYNC, SYNC0, SYNC1, FaultKind


@dataclass
class FrameScan:
    """Where the CRC-valid frames of a dump are.

    Attributes:
        offsets: (K,) int64 byte offsets of the accepted (CRC-valid, non-overlapping) frames.
        rows: (K, 52) uint8 their bytes.
        bad_offsets: (J,) int64 offsets of candidates with sync, type 1 and version 1 whose CRC
            fails and that do not lie inside an accepted frame.
        data: (n,) uint8 the dump.
    """

    offsets: np.ndarray
    rows: np.ndarray
    bad_offsets: np.ndarray
    data: np.ndarray

    @property
    def size(self) -> int:
        return int(self.data.size)


def scan_frames(data: np.ndarray) -> FrameScan:
    """Find every CRC-valid 52-byte frame in ``data`` ((n,) uint8), in bulk."""
    n = data.size
    if n < FRAME_SIZE:
        empty = np.zeros(0, dtype=np.int64)
        return FrameScan(empty, np.zeros((0, FRAME_SIZE), np.uint8), empty, data)
    last = n - FRAME_SIZE + 1  # candidates must hold a whole frame
    cand = np.flatnonzero((data[:last] == SYNC0) & (data[1 : last + 1] == SYNC1))
    cand = cand.astype(np.int64)
    rows = sliding_window_view(data, FRAME_SIZE)[cand]  # (M, 52) copy, row by row
    words = rows.view("<u4")
    ok = crc32_rows(words[:, : CRC_SPAN // 4]) == words[:, CRC_SPAN // 4]
    good = cand[ok]
    keep = _non_overlapping(good)
    # corrupted frames: header looks right, CRC fails, not inside an accepted frame
    header_ok = (rows[:, 2] == FRAME_TYPE_INERTIAL) & (rows[:, 3] == PAYLOAD_VERSION) & ~ok
    # The accepted rows: the candidates' copy itself when every one is accepted (a clean dump),
    # else one selection (not two chained copies): 52 B per frame less at the decode's peak.
    chosen = np.flatnonzero(ok)[keep]
    good_rows = rows if chosen.size == rows.shape[0] else rows[chosen]
    del rows, words
    good = good[keep]
    bad = cand[header_ok]
    if good.size and bad.size:
        j = np.searchsorted(good, bad, side="right") - 1
        inside = (j >= 0) & (bad < good[np.maximum(j, 0)] + FRAME_SIZE)
        bad = bad[~inside]
    return FrameScan(good, np.ascontiguousarray(good_rows), bad, data)


def _non_overlapping(pos: np.ndarray) -> np.ndarray:
    """Mask of the greedy earliest-first choice of non-overlapping frames at sorted ``pos``."""
    keep = np.ones(pos.size, dtype=bool)
    if pos.size < 2 or np.all(np.diff(pos) >= FRAME_SIZE):
        return keep
    # Two CRC-valid frames overlap only when a CRC collides inside a frame: rare, so a loop
    # over the CRC-valid frames (not bytes) is acceptable here.
    end = -1
    for i, p in enumerate(pos.tolist()):
        if p < end:
            keep[i] = False
        else:
            end = p + FRAME_SIZE
    return keep


@dataclass
class BinaryDecode:
    """A decoded binary dump: the record, its diagnostics and where each sample was.

    ``sample_offset`` is (N,) int64, the byte offset of each kept sample's frame in the dump.
    """

    record: ImuRecord
    diagnostics: Diagnostics
    sample_offset: np.ndarray


def decode_binary(
    raw: bytes, *, name: str = "dump", time_tolerance: float = 0.25
) -> tuple[ImuRecord, Diagnostics]:
    """Decode a binary frame dump into (ImuRecord, Diagnostics); see :func:`decode_frames`."""
    out = decode_frames(raw, name=name, time_tolerance=time_tolerance)
    return out.record, out.diagnostics


def decode_frames(
    raw: bytes, *, name: str = "dump", time_tolerance: float = 0.25
) -> BinaryDecode:
    """Decode a binary frame dump into its record, diagnostics and sample byte offsets.

    Args:
        raw: the dump's bytes.
        name: file name used in error messages.
        time_tolerance: a unit-time step may differ from (sequence step x period) by this many
            periods before it is a ``time_jump``.

    Returns:
        The record (body RFU increments in rad and m/s, float64 copies of the float32 values;
        ``time_s`` unit time in s; ``sequence`` unwrapped past 2^32) and the diagnostics, whose
        faults are in byte order and carry unwrapped sequence numbers.

    Raises:
        DumpFormatError: empty dump, or no valid inertial frame in it.
    """
    if len(raw) == 0:
        raise DumpFormatError(f"{name}: empty file (expected 52-byte frames starting AA 44)")
    data = np.frombuffer(raw, dtype=np.uint8)
    scan = scan_frames(data)
    diag = Diagnostics()
    faults: list[tuple[int, Fault]] = []  # (sort key = byte offset, fault)

    frames = scan.rows.view(FRAME_DTYPE).reshape(-1)
    ftype = frames["frame_type"]
    version = frames["version"]
    inertial = (ftype == FRAME_TYPE_INERTIAL) & (version == PAYLOAD_VERSION)
    n_corrupt = int(scan.bad_offsets.size)
    diag.frames_corrupted = n_corrupt
    diag.frames_read = int(scan.offsets.size) + n_corrupt
    diag.frames_valid = int(np.count_nonzero(inertial))
    if diag.frames_valid == 0:
        raise DumpFormatError(
            f"{name}: no valid frame in {len(raw)} bytes (expected sync AA 44, type 1, version 1"
            f" and a matching CRC-32 at bytes 48..51); {n_corrupt} frame(s) failed the CRC"
        )

    for i in np.flatnonzero(ftype != FRAME_TYPE_INERTIAL).tolist():
        off = int(scan.offsets[i])
        faults.append((off, Fault(FaultKind.OTHER_FRAME_TYPE, f"byte {off}: CRC-valid frame of "
                                  f"type {int(ftype[i])} skipped", offset=off)))

    # Views, not copies, when every frame is inertial (the usual dump).
    every = bool(inertial.all())
    offsets = scan.offsets if every else scan.offsets[inertial]
    rows = scan.rows if every else scan.rows[inertial]
    fr = frames if every else frames[inertial]
    keep, period_us, seq = _check_sequence(fr, rows, offsets, time_tolerance, faults, diag)

    # Frames that lost their sample without leaving a CRC-valid frame: corrupted candidates
    # and CRC-valid inertial frames of an unknown payload version. Each claims the sequence
    # number in its header when it falls in a hole of the kept sequence, so a lost frame is
    # one fault (crc_error / unknown_version), not also a gap.
    unknown = (ftype == FRAME_TYPE_INERTIAL) & (version != PAYLOAD_VERSION)
    lost_off = np.concatenate([scan.bad_offsets, scan.offsets[unknown]])
    lost_kind = [FaultKind.CRC_ERROR] * n_corrupt + [FaultKind.UNKNOWN_VERSION] * int(unknown.sum())
    lost_hdr = np.concatenate([
        sliding_window_view(data, 4)[scan.bad_offsets + 4].copy().view("<u4").reshape(-1),
        frames["sequence"][unknown],
    ]).astype(np.int64)
    k_off = offsets[keep]
    k_seq = seq[keep]
    claimed = _claim_lost(lost_off, lost_hdr, k_off, k_seq)
    for off, kind, s_claim, i_ver in zip(
        lost_off.tolist(), lost_kind, claimed.tolist(), range(len(lost_kind)), strict=True
    ):
        sq = None if s_claim < 0 else int(s_claim)
        where = f" (sequence {sq})" if sq is not None else ""
        if kind == FaultKind.CRC_ERROR:
            msg = f"byte {off}: frame{where} failed the CRC-32 check; dropped"
        else:
            v = int(version[unknown][i_ver - n_corrupt])
            msg = f"byte {off}: inertial frame{where} of payload version {v} (expected 1) skipped"
        faults.append((off, Fault(kind, msg, offset=off, seq_first=sq, seq_last=sq)))

    _report_gaps(k_off, k_seq, np.sort(claimed[claimed >= 0]), faults, diag)
    _report_spans(scan, lost_off, offsets, seq, keep, faults, diag)

    keep &= _check_values(fr, offsets, seq, faults)
    _check_status(fr["status"][keep], offsets[keep], seq[keep], faults)

    if not keep.all():
        fr = fr[keep]
    record = ImuRecord(
        time_s=fr["time_us"].astype(np.float64) * S_PER_US,
        dtheta_rad=fr["dtheta_rad"].astype(np.float64),
        dv_mps=fr["dv_mps"].astype(np.float64),
        period_s=period_us * S_PER_US,
        temperature_c=fr["temperature_centi_c"].astype(np.float64) * TEMPERATURE_LSB_C,
        status=fr["status"].astype(np.uint16),
        sequence=seq[keep],
    )
    faults.sort(key=lambda kf: kf[0])
    diag.faults = [f for _, f in faults]
    return BinaryDecode(record, diag, offsets[keep])


def _claim_lost(
    lost_off: np.ndarray, lost_hdr: np.ndarray, k_off: np.ndarray, k_seq: np.ndarray
) -> np.ndarray:
    """Unwrapped sequence number each lost frame held, or -1 when its header cannot say.

    A lost frame between kept frames A and B (by byte offset) claims its header's sequence
    number, unwrapped next to A's, when it lies strictly between A's and B's and no other lost
    frame claimed it first.
    """
    out = np.full(lost_off.size, -1, dtype=np.int64)
    if lost_off.size == 0 or k_off.size == 0:
        return out
    j = np.searchsorted(k_off, lost_off) - 1  # kept frame before
    has_prev = j >= 0
    prev = k_seq[np.maximum(j, 0)]
    # after the last kept frame, a header may run at most half the counter ahead
    nxt = np.where(j + 1 < k_seq.size, k_seq[np.minimum(j + 1, k_seq.size - 1)],
                   prev + SEQUENCE_MODULUS // 2)
    cand = sequence_after(prev, lost_hdr)
    ok = has_prev & (cand > prev) & (cand < nxt)
    out[ok] = cand[ok]
    # one claim per sequence number (the first in byte order)
    order = np.argsort(lost_off, kind="stable")
    seen: set[int] = set()
    for i in order[ok[order]].tolist():
        if int(out[i]) in seen:
            out[i] = -1
        seen.add(int(out[i]))
    return out


def _report_gaps(
    k_off: np.ndarray,
    k_seq: np.ndarray,
    claimed: np.ndarray,
    faults: list[tuple[int, Fault]],
    diag: Diagnostics,
) -> None:
    """A ``gap`` fault per run of sequence numbers that no kept or lost frame holds."""
    ds = np.diff(k_seq)
    for k in np.flatnonzero(ds > 1).tolist():
        lo, hi = int(k_seq[k]) + 1, int(k_seq[k + 1]) - 1
        held = claimed[(claimed >= lo) & (claimed <= hi)]
        missing = np.setdiff1d(np.arange(lo, hi + 1), held)
        off = int(k_off[k + 1])
        for a, b in _runs_of_consecutive(missing):
            count = b - a + 1
            diag.gaps += 1
            diag.samples_missing += count
            faults.append((off, Fault(
                FaultKind.GAP, f"byte {off}: sequence {a}..{b} missing ({count} sample(s)) before "
                               "this frame", offset=off, seq_first=a, seq_last=b, count=count)))


def _runs_of_consecutive(values: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) of the runs of consecutive integers in sorted unique ``values``."""
    first, last = runs(values - np.arange(values.size))
    return list(zip(values[first].tolist(), values[last].tolist(), strict=True))


def _report_spans(
    scan: FrameScan,
    lost_off: np.ndarray,
    offsets: np.ndarray,
    seq: np.ndarray,
    keep: np.ndarray,
    faults: list[tuple[int, Fault]],
    diag: Diagnostics,
) -> None:
    """Faults for bytes that neither an accepted frame nor a lost (corrupted) frame explains.

    Before the first frame: ``garbage``; between frames: ``resync`` (seq_first = the sequence
    of the frame the decoder resynchronised on); after the last: ``truncated`` when shorter
    than a frame (seq from its header when the bytes hold it), else ``garbage``.
    """
    starts = np.concatenate([[0], scan.offsets + FRAME_SIZE])
    ends = np.concatenate([scan.offsets, [scan.size]])
    lost = np.sort(lost_off)
    k_off, k_seq = offsets[keep], seq[keep]
    for k in np.flatnonzero(ends > starts).tolist():
        a, b = int(starts[k]), int(ends[k])
        covered = np.zeros(b - a, dtype=bool)
        for c in lost[(lost >= a) & (lost < b)].tolist():
            covered[c - a : min(c + FRAME_SIZE, b) - a] = True
        free = np.flatnonzero(~covered)
        if free.size == 0:
            continue
        nbytes = int(free.size)
        at = a + int(free[0])
        first = last = None
        if k == 0:
            kind, what = FaultKind.GARBAGE, f"{nbytes} byte(s) before the first valid frame skipped"
        elif k == len(starts) - 1:
            if b - a < FRAME_SIZE:
                kind = FaultKind.TRUNCATED
                what = f"truncated last frame: {nbytes} byte(s) at the end"
                chunk = scan.data[a:b].tobytes()
                if len(chunk) >= 8 and chunk[:2] == SYNC and k_seq.size:
                    hdr = int.from_bytes(chunk[4:8], "little")
                    prev = int(k_seq[-1])
                    first = last = int(sequence_after(prev, hdr))
            else:
                kind = FaultKind.GARBAGE
                what = f"{nbytes} byte(s) after the last valid frame skipped"
        else:
            j = int(np.searchsorted(k_off, b))
            first = int(k_seq[j]) if j < k_seq.size and int(k_off[j]) == b else None
            kind, what = FaultKind.RESYNC, f"{nbytes} byte(s) skipped, resynchronised at byte {b}"
            if first is not None:
                what += f" (sequence {first})"
            diag.resyncs += 1
        faults.append((at, Fault(kind, f"byte {at}: {what}", offset=at, seq_first=first,
                                 seq_last=last, count=nbytes)))


def _true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index pairs of the runs of True in a 1-D mask."""
    first, last = runs(mask)
    true = mask[first]
    return list(zip(first[true].tolist(), last[true].tolist(), strict=True))


def _check_sequence(
    fr: np.ndarray,
    rows: np.ndarray,
    offsets: np.ndarray,
    tol: float,
    faults: list[tuple[int, Fault]],
    diag: Diagnostics,
) -> tuple[np.ndarray, int, np.ndarray]:
    """Unwrap sequences, drop repeats and out-of-order frames, report time jumps.

    Returns (keep mask, period in us, unwrapped sequence (int64) of every frame).
    """
    seq = unwrap_sequence(fr["sequence"])
    n = seq.size
    keep = np.ones(n, dtype=bool)

    # repeats of an earlier sequence number (first occurrence kept)
    order = np.argsort(seq, kind="stable")
    s_sorted = seq[order]
    rep = np.zeros(n, dtype=bool)
    rep[order[1:][s_sorted[1:] == s_sorted[:-1]]] = True
    if rep.any():
        first_idx = np.empty(n, dtype=np.int64)
        grp = np.concatenate([[True], s_sorted[1:] != s_sorted[:-1]])
        first_of_group = order[np.flatnonzero(grp)][np.cumsum(grp) - 1]
        first_idx[order] = first_of_group
        for i in np.flatnonzero(rep).tolist():
            j = int(first_idx[i])
            exact = bool(np.array_equal(rows[i], rows[j]))
            off = int(offsets[i])
            s = int(seq[i])
            if exact:
                msg = (f"byte {off}: exact duplicate of the frame at byte {int(offsets[j])} "
                       f"(sequence {s}); dropped")
                diag.duplicates_dropped += 1
            else:
                msg = (f"byte {off}: sequence {s} repeated with different content (first at byte "
                       f"{int(offsets[j])}); kept the first, dropped this one")
            faults.append((off, Fault(FaultKind.DUPLICATE, msg, offset=off, seq_first=s,
                                      seq_last=s)))
        keep &= ~rep

    # frames going backwards past the newest kept sequence number
    idx = np.flatnonzero(keep)
    s_keep = seq[idx]
    prev_max = np.maximum.accumulate(np.concatenate([[s_keep[0] - 1], s_keep[:-1]]))
    back = s_keep <= prev_max
    for i in idx[back].tolist():
        off = int(offsets[i])
        s = int(seq[i])
        faults.append((off, Fault(FaultKind.TIME_JUMP,
                                  f"byte {off}: sequence {s} out of order; dropped",
                                  offset=off, seq_first=s, seq_last=s)))
    keep[idx[back]] = False

    idx = np.flatnonzero(keep)
    s_keep = seq[idx]
    t_us = fr["time_us"][idx].astype(np.int64)
    ds = np.diff(s_keep)
    dt = np.diff(t_us)
    steps = dt[ds == 1]
    if steps.size:
        period_us = int(np.median(steps))
    elif ds.size:
        period_us = int(np.median(dt / ds))
    else:
        period_us = 10_000  # a single frame: the unit class's 100 Hz
    if period_us <= 0:
        raise DumpFormatError("unit time does not increase between frames (median step <= 0 us)")

    mismatch = np.abs(dt - ds * period_us) > tol * period_us
    for k in np.flatnonzero(mismatch).tolist():
        i = int(idx[k + 1])
        off = int(offsets[i])
        s0, s1 = int(s_keep[k]), int(s_keep[k + 1])
        faults.append((off, Fault(
            FaultKind.TIME_JUMP, f"byte {off}: unit time stepped {int(dt[k])} us from sequence "
                                 f"{s0} to {s1}, expected {int(ds[k]) * period_us} us",
            offset=off, seq_first=s0, seq_last=s1, count=1)))
    return keep, period_us, seq


def _check_values(
    fr: np.ndarray, offsets: np.ndarray, seq: np.ndarray, faults: list[tuple[int, Fault]]
) -> np.ndarray:
    """Mask of frames whose increments are all finite; a ``bad_value`` fault per bad run."""
    finite = np.isfinite(fr["dtheta_rad"]).all(axis=1) & np.isfinite(fr["dv_mps"]).all(axis=1)
    for a, b in _true_runs(~finite):
        off = int(offsets[a])
        s0, s1 = int(seq[a]), int(seq[b])
        faults.append((off, Fault(
            FaultKind.BAD_VALUE, f"byte {off}: NaN/inf increments in {b - a + 1} CRC-valid "
                                 f"frame(s), sequence {s0}..{s1}; dropped",
            offset=off, seq_first=s0, seq_last=s1, count=b - a + 1)))
    return finite


def _check_status(
    status: np.ndarray, offsets: np.ndarray, seq: np.ndarray, faults: list[tuple[int, Fault]]
) -> None:
    """An ``invalid_status`` / ``bit_failed`` fault per run of frames with that condition."""
    invalid = (status & STATUS_ALL_VALID) != STATUS_ALL_VALID
    failed = (status & STATUS_BIT_FAILED) != 0
    if status.size == 0:
        return
    starts, ends = runs(status)  # spans of constant status word: each finding is one span
    for mask, kind, what in (
        (invalid, FaultKind.INVALID_STATUS, "sensor valid bits cleared"),
        (failed, FaultKind.BIT_FAILED, "built-in test failed"),
    ):
        for a, b in zip(starts[mask[starts]].tolist(), ends[mask[starts]].tolist(), strict=True):
            off = int(offsets[a])
            s0, s1 = int(seq[a]), int(seq[b])
            faults.append((off, Fault(
                kind, f"byte {off}: {what} (status 0x{int(status[a]):04x}) in {b - a + 1} "
                      f"frame(s), sequence {s0}..{s1}",
                offset=off, seq_first=s0, seq_last=s1, count=b - a + 1)))
