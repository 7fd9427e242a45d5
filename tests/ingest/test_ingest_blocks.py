"""Ingest block by block: faults that fall exactly on a block boundary give the same findings,
samples and archive as decoding the dump whole.

The dump is built here from the format's dtype (docs/formats.md §1), not by the simulator, so
every fault's byte offset and sequence number is known. It holds, in this order: a sequence
counter that wraps past 2^32, a gap of 3 frames, junk bytes before a frame (a resync), a
corrupted frame, an exact duplicate, a run of NaN frames and a span of cleared valid bits. The
dump is then decoded with read blocks that end exactly at, one byte after, in the middle of and
one byte before the end of each fault's frame, and with sample blocks that end at the sample
before and at each fault's sample.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from support.sample_data import PSINS_IMU as PSINS

from pipeline.core.session import Session
from pipeline.core.vocabulary import IMU_DATA_TOPIC, INGEST_LOG_TOPIC, SYNC, FaultKind
from pipeline.ingest.binary import decode_frames
from pipeline.ingest.dumpformat import CRC_SPAN, FRAME_DTYPE, FRAME_SIZE
from pipeline.ingest.stage import ingest
from pipeline.sim.config import SimConfig
from pipeline.sim.encode import csv_metadata, encode_csv
from pipeline.sim.record import simulate_record

N = 600
SEQ0 = 2**32 - 300  # the counter wraps at frame 300
PERIOD_US = 2_500  # 400 Hz
GAP = range(100, 103)  # frames never written
RESYNC_AT, RESYNC_BYTES = 250, 10  # junk before this frame
CORRUPT = 200  # a byte of its payload flipped: the CRC fails
DUPLICATE = 400  # written twice
NAN = range(450, 456)
INVALID = range(500, 521)  # valid bits cleared


def _frames() -> np.ndarray:
    i = np.arange(N, dtype=np.int64)
    fr = np.zeros(N, dtype=FRAME_DTYPE)
    fr["sync"] = np.frombuffer(SYNC, dtype=np.uint8)
    fr["frame_type"] = 1
    fr["version"] = 1
    fr["sequence"] = ((SEQ0 + i) % 2**32).astype(np.uint32)
    fr["time_us"] = (1_000_000 + i * PERIOD_US).astype(np.uint64)
    rng = np.random.default_rng(5)
    fr["dtheta_rad"] = rng.normal(0, 1e-6, (N, 3)).astype(np.float32)
    fr["dv_mps"] = (rng.normal(0, 1e-4, (N, 3)) + [0, 0, 9.8 * PERIOD_US * 1e-6]).astype(
        np.float32)
    fr["temperature_centi_c"] = (2500 + i // 40).astype(np.int16)
    fr["status"] = 0b111111
    fr["status"][list(INVALID)] = 0b111011
    fr["dtheta_rad"][list(NAN), 1] = np.nan
    raw = fr.tobytes()
    fr["crc32"] = [zlib.crc32(raw[k : k + CRC_SPAN]) for k in range(0, len(raw), FRAME_SIZE)]
    return fr


def _dump() -> tuple[bytes, dict[int, int]]:
    """The dump and the byte offset where each written frame starts."""
    fr = _frames()
    out = bytearray()
    where: dict[int, int] = {}
    for k in range(N):
        if k in GAP:
            continue
        if k == RESYNC_AT:
            out += bytes(range(1, RESYNC_BYTES + 1))  # no 0xAA: cannot start a false sync
        where[k] = len(out)
        frame = bytearray(fr[k : k + 1].tobytes())
        if k == CORRUPT:
            frame[20] ^= 0x40
        out += frame
        if k == DUPLICATE:
            where[-DUPLICATE] = len(out)
            out += frame
    return bytes(out), where


RAW, WHERE = _dump()
#: Byte offsets of the frames where something happens.
EVENTS = [WHERE[GAP.stop], WHERE[RESYNC_AT] - RESYNC_BYTES, WHERE[RESYNC_AT], WHERE[CORRUPT],
          WHERE[-DUPLICATE], WHERE[NAN.start], WHERE[INVALID.start], WHERE[300]]


@pytest.fixture(scope="module")
def whole():
    return decode_frames(RAW, name="b.bin", block_bytes=len(RAW) + 1, block_frames=N + 10)


def test_whole_decode_reports_each_fault_at_its_byte_and_sequence(whole) -> None:
    diag = whole.diagnostics
    by_kind: dict[str, list] = {}
    for f in diag.faults:
        by_kind.setdefault(f.kind, []).append(f)
    assert sorted(by_kind) == sorted([FaultKind.GAP, FaultKind.RESYNC, FaultKind.CRC_ERROR,
                                      FaultKind.DUPLICATE, FaultKind.BAD_VALUE,
                                      FaultKind.INVALID_STATUS])
    (gap,) = by_kind[FaultKind.GAP]
    assert (gap.offset, gap.seq_first, gap.seq_last, gap.count) == (
        WHERE[GAP.stop], SEQ0 + GAP.start, SEQ0 + GAP.stop - 1, len(GAP))
    (resync,) = by_kind[FaultKind.RESYNC]
    assert (resync.offset, resync.count, resync.seq_first) == (
        WHERE[RESYNC_AT] - RESYNC_BYTES, RESYNC_BYTES, SEQ0 + RESYNC_AT)
    (crc,) = by_kind[FaultKind.CRC_ERROR]  # it claims its own number: no gap for it
    assert (crc.offset, crc.seq_first) == (WHERE[CORRUPT], SEQ0 + CORRUPT)
    (dup,) = by_kind[FaultKind.DUPLICATE]
    assert (dup.offset, dup.seq_first) == (WHERE[-DUPLICATE], SEQ0 + DUPLICATE)
    assert "exact duplicate" in dup.message and f"byte {WHERE[DUPLICATE]}" in dup.message
    (nan,) = by_kind[FaultKind.BAD_VALUE]
    assert (nan.offset, nan.count, nan.seq_first) == (WHERE[NAN.start], len(NAN), SEQ0 + NAN.start)
    (inv,) = by_kind[FaultKind.INVALID_STATUS]
    assert (inv.offset, inv.count, inv.seq_first, inv.seq_last) == (
        WHERE[INVALID.start], len(INVALID), SEQ0 + INVALID.start, SEQ0 + INVALID.stop - 1)
    assert [f.offset for f in diag.faults] == sorted(f.offset for f in diag.faults)
    assert (diag.gaps, diag.samples_missing, diag.frames_corrupted, diag.duplicates_dropped,
            diag.resyncs) == (1, 3, 1, 1, 1)
    # the samples: every frame but the gap, the corrupted one and the NaN ones, unwrapped
    # across 2^32 (frame 300 is sequence 2^32), each at the byte it was written
    kept = [k for k in range(N) if k not in GAP and k != CORRUPT and k not in NAN]
    assert np.array_equal(whole.record.sequence, SEQ0 + np.array(kept))
    assert whole.record.sequence[kept.index(300)] == 2**32
    assert np.array_equal(whole.sample_offset, [WHERE[k] for k in kept])
    assert whole.record.period_s == PERIOD_US * 1e-6


def _same(a, b) -> None:
    assert a.diagnostics == b.diagnostics
    assert np.array_equal(a.sample_offset, b.sample_offset)
    for name in ("time_s", "dtheta_rad", "dv_mps", "temperature_c", "status", "sequence"):
        assert np.array_equal(getattr(a.record, name), getattr(b.record, name)), name
    assert a.record.period_s == b.record.period_s


@pytest.mark.parametrize("event", EVENTS)
@pytest.mark.parametrize("shift", [0, 1, FRAME_SIZE // 2, FRAME_SIZE - 1, FRAME_SIZE])
def test_read_block_ending_at_a_fault_changes_nothing(whole, event: int, shift: int) -> None:
    # The first read ends `shift` bytes after the fault's frame starts (0: exactly at it);
    # every later one after as many bytes again.
    block = event + shift
    _same(decode_frames(RAW, name="b.bin", block_bytes=block, block_frames=97), whole)


@pytest.mark.parametrize("frames", [1, 2, 99, 100, 199, 200, 299, 300, 449, 450])
def test_sample_block_ending_at_a_fault_changes_nothing(whole, frames: int) -> None:
    _same(decode_frames(RAW, name="b.bin", block_bytes=4096, block_frames=frames), whole)


def test_repeat_of_a_frame_many_blocks_back_is_an_exact_duplicate(whole) -> None:
    # A copy of frame 10 appended at the end: its first occurrence is read back from an early
    # block (through the run index of kept frames), compared byte for byte.
    raw = RAW + RAW[WHERE[10] : WHERE[10] + FRAME_SIZE]
    out = decode_frames(raw, name="b.bin", block_bytes=500, block_frames=50)
    ref = decode_frames(raw, name="b.bin", block_bytes=len(raw) + 1)
    _same(out, ref)
    last = out.diagnostics.faults[-1]
    assert (last.kind, last.offset, last.seq_first) == (FaultKind.DUPLICATE, len(RAW), SEQ0 + 10)
    assert f"exact duplicate of the frame at byte {WHERE[10]}" in last.message


def _log_and_count(path: Path) -> tuple[list[str], int]:
    texts, n_imu = [], 0
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for _schema, channel, message in reader.iter_messages(topics=[INGEST_LOG_TOPIC,
                                                                      IMU_DATA_TOPIC]):
            if channel.topic == IMU_DATA_TOPIC:
                n_imu += 1
            else:
                texts.append(message.data)
    return texts, n_imu


def test_archive_written_in_small_blocks_is_byte_for_byte_the_whole_one(tmp_path, whole) -> None:
    dump = tmp_path / "b.bin"
    dump.write_bytes(RAW)
    session = Session(latitude_deg=55.75, heading_ref_deg=0.0)
    one = ingest(dump, tmp_path / "one.mcap", session=session, start_utc="2011-02-03T09:15:00Z",
                 block_bytes=len(RAW) + 1, block_frames=N + 10)
    many = ingest(dump, tmp_path / "many.mcap", session=session,
                  start_utc="2011-02-03T09:15:00Z", block_bytes=WHERE[CORRUPT] + 1,
                  block_frames=NAN.start - 1)
    assert (tmp_path / "one.mcap").read_bytes() == (tmp_path / "many.mcap").read_bytes()
    assert one.counters() == many.counters()
    texts, n_imu = _log_and_count(tmp_path / "many.mcap")
    assert n_imu == len(whole.record) == N - len(GAP) - 1 - len(NAN)
    assert len(texts) == len(whole.diagnostics.faults) == 6
    assert any(f"byte {WHERE[CORRUPT]}".encode() in t for t in texts)


def _text_export(rate_header: bool) -> tuple[bytes, int]:
    """2.5 s at 400 Hz as the vendor exports it, samples 300..302 missing (a gap) and sample
    600 stamped 0.4 periods late (two time steps that are no whole number of periods); the
    1 Hz temperature means straddle blocks. Returns (bytes, line of sample 0)."""
    cfg = SimConfig(duration_s=2.5, rate_hz=400.0, seed=4)
    record, _ = simulate_record(cfg)
    record.time_s[600] += 0.4 / cfg.rate_hz
    keep = np.ones(len(record), dtype=bool)
    keep[300:303] = False
    meta = csv_metadata(cfg)
    if not rate_header:
        meta.pop("rate_hz")
    text = encode_csv(record.slice(keep), meta)
    lines = text.split("\n")
    first = next(i for i, ln in enumerate(lines) if not ln.startswith("#")) + 2
    return text.encode("utf-8"), first


@pytest.mark.parametrize("rate_header", [True, False])
def test_text_export_with_block_ends_at_its_faults_is_byte_for_byte_the_whole_one(
        tmp_path, rate_header: bool) -> None:
    raw, line0 = _text_export(rate_header)
    dump = tmp_path / "t.csv"
    dump.write_bytes(raw)
    whole = ingest(dump, tmp_path / "whole.mcap", block_bytes=len(raw) + 1)
    gap_line = line0 + 300  # the sample after the gap: the 301st line of data
    jump_line = line0 + 600 - 3
    faults = [(f.kind, f.line, f.count) for f in whole.diagnostics.faults]
    assert faults == [(FaultKind.GAP, gap_line, 3), (FaultKind.TIME_JUMP, jump_line, 1),
                      (FaultKind.TIME_JUMP, jump_line + 1, 1)]
    assert whole.messages[IMU_DATA_TOPIC] == 1000 - 3
    starts = [0] + [i + 1 for i, b in enumerate(raw) if b == 0x0A]  # byte where each line starts
    ref = (tmp_path / "whole.mcap").read_bytes()
    for line in (gap_line, jump_line, jump_line + 1):
        at = starts[line - 1]
        for block in (at, at + 1, at + 7, at - 1):
            out = tmp_path / f"b{block}.mcap"
            res = ingest(dump, out, block_bytes=block)
            assert res.diagnostics == whole.diagnostics
            assert out.read_bytes() == ref, (line, block)


def test_psins_file_in_small_blocks_is_byte_for_byte_the_whole_one(tmp_path) -> None:
    # the real PSINS record (184,718 samples): blocks of 100,003 bytes end inside data lines
    whole = ingest(PSINS, tmp_path / "whole.mcap", block_bytes=PSINS.stat().st_size + 1)
    many = ingest(PSINS, tmp_path / "many.mcap", block_bytes=100_003)
    assert whole.samples == many.samples == 184_718
    assert (tmp_path / "whole.mcap").read_bytes() == (tmp_path / "many.mcap").read_bytes()
