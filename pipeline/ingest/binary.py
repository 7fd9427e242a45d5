"""Decoder of the unit's binary frame stream (formats/unit-dump.md §1) into an ImuRecord.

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
* on the inertial frames, in file order: sequence numbers are unwrapped past 2^32; an exact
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
from pipeline.model import (
    STATUS_ALL_VALID,
    STATUS_BIT_FAILED,
    Diagnostics,
    Fault,
    ImuRecord,
)

SYNC0, SYNC1 = 0xAA, 0x44
SEQ_MOD = 1 << 32


@dataclass
class FrameScan:
    """Where the CRC-valid frames of a dump are.

    Attributes:
        offsets: (K,) int64 byte offsets of the accepted (CRC-valid, non-overlapping) frames.
        rows: (K, 52) uint8 their bytes.
        bad_offsets: (J,) int64 offsets of candidates with sync, type 1 and version 1 whose CRC
            fails and that do not lie inside an accepted frame.
        size: length of the dump in bytes.
    """

    offsets: np.ndarray
    rows: np.ndarray
    bad_offsets: np.ndarray
    size: int


def scan_frames(data: np.ndarray) -> FrameScan:
    """Find every CRC-valid 52-byte frame in ``data`` ((n,) uint8), in bulk."""
    n = data.size
    if n < FRAME_SIZE:
        empty = np.zeros(0, dtype=np.int64)
        return FrameScan(empty, np.zeros((0, FRAME_SIZE), np.uint8), empty, n)
    last = n - FRAME_SIZE + 1  # candidates must hold a whole frame
    cand = np.flatnonzero((data[:last] == SYNC0) & (data[1 : last + 1] == SYNC1))
    cand = cand.astype(np.int64)
    rows = data[cand[:, None] + np.arange(FRAME_SIZE)]
    words = rows.view("<u4")
    ok = crc32_rows(words[:, : CRC_SPAN // 4]) == words[:, CRC_SPAN // 4]
    good = cand[ok]
    keep = _non_overlapping(good)
    good_rows = rows[ok][keep]
    good = good[keep]
    # corrupted frames: header looks right, CRC fails, not inside an accepted frame
    header_ok = (rows[:, 2] == FRAME_TYPE_INERTIAL) & (rows[:, 3] == PAYLOAD_VERSION) & ~ok
    bad = cand[header_ok]
    if good.size and bad.size:
        j = np.searchsorted(good, bad, side="right") - 1
        inside = (j >= 0) & (bad < good[np.maximum(j, 0)] + FRAME_SIZE)
        bad = bad[~inside]
    return FrameScan(good, np.ascontiguousarray(good_rows), bad, n)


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


def decode_binary(
    raw: bytes, *, name: str = "dump", time_tolerance: float = 0.25
) -> tuple[ImuRecord, Diagnostics]:
    """Decode a binary frame dump into (ImuRecord, Diagnostics).

    Args:
        raw: the dump's bytes.
        name: file name used in error messages.
        time_tolerance: a unit-time step may differ from (sequence step x period) by this many
            periods before it is a ``time_jump``.

    Returns:
        The record (body RFU increments in rad and m/s, float64 copies of the float32 values;
        ``time_s`` unit time in s; ``sequence`` unwrapped) and the diagnostics.

    Raises:
        DumpFormatError: empty dump, or no valid inertial frame in it.
    """
    if len(raw) == 0:
        raise DumpFormatError(f"{name}: empty file (expected 52-byte frames starting AA 44)")
    data = np.frombuffer(raw, dtype=np.uint8)
    scan = scan_frames(data)
    diag = Diagnostics()
    faults: list[tuple[int, Fault]] = []  # (sort key = byte offset, fault)

    _report_spans(scan, name, faults)

    frames = scan.rows.view(FRAME_DTYPE).reshape(-1)
    ftype = frames["frame_type"]
    version = frames["version"]
    inertial = (ftype == FRAME_TYPE_INERTIAL) & (version == PAYLOAD_VERSION)
    for mask, kind, what in (
        (ftype != FRAME_TYPE_INERTIAL, "other_frame_type", "frame of type {t} skipped"),
        ((ftype == FRAME_TYPE_INERTIAL) & (version != PAYLOAD_VERSION), "unknown_version",
         "inertial frame with payload version {v} (expected 1) skipped"),
    ):
        for i in np.flatnonzero(mask).tolist():
            off = int(scan.offsets[i])
            msg = what.format(t=int(ftype[i]), v=int(version[i]))
            faults.append((off, Fault(kind, f"byte {off}: {msg}", offset=off, count=1)))

    n_corrupt = int(scan.bad_offsets.size)
    diag.frames_corrupted = n_corrupt
    diag.frames_read = int(scan.offsets.size) + n_corrupt
    diag.frames_valid = int(np.count_nonzero(inertial))
    diag.resyncs = sum(1 for _, f in faults if f.kind == "resync")

    if diag.frames_valid == 0:
        raise DumpFormatError(
            f"{name}: no valid frame in {len(raw)} bytes (expected sync AA 44, type 1, version 1"
            f" and a matching CRC-32 at bytes 48..51); {n_corrupt} frame(s) failed the CRC"
        )

    offsets = scan.offsets[inertial]
    rows = scan.rows[inertial]
    fr = frames[inertial]
    keep, period_us, seq = _check_sequence(fr, rows, offsets, time_tolerance, faults, diag)
    keep &= _check_values(fr, offsets, seq, faults)
    _check_status(fr["status"][keep], offsets[keep], seq[keep], faults)

    fr = fr[keep]
    record = ImuRecord(
        time_s=fr["time_us"].astype(np.float64) * 1e-6,
        dtheta_rad=fr["dtheta_rad"].astype(np.float64),
        dv_mps=fr["dv_mps"].astype(np.float64),
        period_s=period_us * 1e-6,
        temperature_c=fr["temperature_centi_c"].astype(np.float64) * TEMPERATURE_LSB_C,
        status=fr["status"].astype(np.uint16),
        sequence=seq[keep],
    )
    faults.sort(key=lambda kf: kf[0])
    diag.faults = [f for _, f in faults]
    return record, diag


def _report_spans(scan: FrameScan, name: str, faults: list[tuple[int, Fault]]) -> None:
    """Faults for the bytes no accepted frame covers, and the corrupted frames inside them."""
    starts = np.concatenate([[0], scan.offsets + FRAME_SIZE])
    ends = np.concatenate([scan.offsets, [scan.size]])
    for k in np.flatnonzero(ends > starts).tolist():
        a, b = int(starts[k]), int(ends[k])
        nbytes = b - a
        if k == 0:
            kind, what = "garbage", f"{nbytes} byte(s) before the first valid frame skipped"
        elif k == len(starts) - 1:
            if nbytes < FRAME_SIZE:
                kind, what = "truncated", f"truncated last frame: {nbytes} byte(s) at the end"
            else:
                kind, what = "garbage", f"{nbytes} byte(s) after the last valid frame skipped"
        else:
            kind, what = "resync", f"{nbytes} byte(s) skipped, resynchronised at byte {b}"
        faults.append((a, Fault(kind, f"byte {a}: {what}", offset=a, count=nbytes)))
    if scan.bad_offsets.size:
        # header sequence of a corrupted frame, for the message only (it may be corrupt too)
        for off in scan.bad_offsets.tolist():
            faults.append(
                (off, Fault("crc_error", f"byte {off}: frame failed the CRC-32 check; dropped",
                            offset=off, count=1))
            )


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index pairs of the runs of True in a 1-D mask."""
    if not mask.any():
        return []
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), (np.flatnonzero(d == -1) - 1).tolist(),
                    strict=True))


def _check_sequence(
    fr: np.ndarray,
    rows: np.ndarray,
    offsets: np.ndarray,
    tol: float,
    faults: list[tuple[int, Fault]],
    diag: Diagnostics,
) -> tuple[np.ndarray, int, np.ndarray]:
    """Unwrap sequences, drop repeats and out-of-order frames, report gaps and time jumps.

    Returns (keep mask, period in us, unwrapped sequence (int64) of every frame).
    """
    raw_seq = fr["sequence"].astype(np.int64)
    d = np.diff(raw_seq) % SEQ_MOD
    d = np.where(d >= SEQ_MOD // 2, d - SEQ_MOD, d)
    seq = np.concatenate([[raw_seq[0]], raw_seq[0] + np.cumsum(d)])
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
            s = int(seq[i]) % SEQ_MOD
            if exact:
                msg = (f"byte {off}: exact duplicate of the frame at byte {int(offsets[j])} "
                       f"(sequence {s}); dropped")
                diag.duplicates_dropped += 1
            else:
                msg = (f"byte {off}: sequence {s} repeated with different content (first at byte "
                       f"{int(offsets[j])}); kept the first, dropped this one")
            faults.append((off, Fault("duplicate", msg, offset=off, seq_first=s, seq_last=s)))
        keep &= ~rep

    # frames going backwards past the newest kept sequence number
    idx = np.flatnonzero(keep)
    s_keep = seq[idx]
    prev_max = np.maximum.accumulate(np.concatenate([[s_keep[0] - 1], s_keep[:-1]]))
    back = s_keep <= prev_max
    for i in idx[back].tolist():
        off = int(offsets[i])
        s = int(seq[i]) % SEQ_MOD
        faults.append((off, Fault("time_jump", f"byte {off}: sequence {s} out of order; dropped",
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

    for k in np.flatnonzero(ds > 1).tolist():
        i = int(idx[k + 1])
        off = int(offsets[i])
        first = int(s_keep[k]) + 1
        last = int(s_keep[k + 1]) - 1
        count = last - first + 1
        diag.gaps += 1
        diag.samples_missing += count
        faults.append((off, Fault(
            "gap", f"byte {off}: sequence {first % SEQ_MOD}..{last % SEQ_MOD} missing "
                   f"({count} sample(s)) before this frame",
            offset=off, seq_first=first % SEQ_MOD, seq_last=last % SEQ_MOD, count=count)))

    mismatch = np.abs(dt - ds * period_us) > tol * period_us
    for k in np.flatnonzero(mismatch).tolist():
        i = int(idx[k + 1])
        off = int(offsets[i])
        s0, s1 = int(s_keep[k]) % SEQ_MOD, int(s_keep[k + 1]) % SEQ_MOD
        faults.append((off, Fault(
            "time_jump", f"byte {off}: unit time stepped {int(dt[k])} us from sequence {s0} to "
                         f"{s1}, expected {int(ds[k]) * period_us} us",
            offset=off, seq_first=s0, seq_last=s1, count=1)))
    return keep, period_us, seq


def _check_values(
    fr: np.ndarray, offsets: np.ndarray, seq: np.ndarray, faults: list[tuple[int, Fault]]
) -> np.ndarray:
    """Mask of frames whose increments are all finite; a ``bad_value`` fault per bad run."""
    finite = np.isfinite(fr["dtheta_rad"]).all(axis=1) & np.isfinite(fr["dv_mps"]).all(axis=1)
    for a, b in _runs(~finite):
        off = int(offsets[a])
        s0, s1 = int(seq[a]) % SEQ_MOD, int(seq[b]) % SEQ_MOD
        faults.append((off, Fault(
            "bad_value", f"byte {off}: NaN/inf increments in {b - a + 1} CRC-valid frame(s), "
                         f"sequence {s0}..{s1}; dropped",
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
    # spans of constant status word: each finding is one span
    starts = np.flatnonzero(np.concatenate([[True], status[1:] != status[:-1]]))
    ends = np.concatenate([starts[1:], [status.size]]) - 1
    for mask, kind, what in (
        (invalid, "invalid_status", "sensor valid bits cleared"),
        (failed, "bit_failed", "built-in test failed"),
    ):
        for a, b in zip(starts[mask[starts]].tolist(), ends[mask[starts]].tolist(), strict=True):
            off = int(offsets[a])
            s0, s1 = int(seq[a]) % SEQ_MOD, int(seq[b]) % SEQ_MOD
            faults.append((off, Fault(
                kind, f"byte {off}: {what} (status 0x{int(status[a]):04x}) in {b - a + 1} "
                      f"frame(s), sequence {s0}..{s1}",
                offset=off, seq_first=s0, seq_last=s1, count=b - a + 1)))
