"""Binary frame decoder: faults found exactly as injected, values recovered bit for bit."""

from __future__ import annotations

import zlib
from collections import Counter

import numpy as np
import pytest

from pipeline.core.errors import DumpFormatError
from pipeline.core.vocabulary import STATUS_ALL_VALID
from pipeline.ingest.binary import decode_binary, mean_clock_step_us
from pipeline.ingest.crc import crc32_rows
from pipeline.ingest.dumpformat import FRAME_SIZE
from pipeline.sim.config import SimConfig
from pipeline.sim.encode import encode_bin, fill_crc, record_to_frames
from pipeline.sim.faults import FaultSpec
from pipeline.sim.record import simulate_record

# A short record whose counter wraps past 2^32 in the middle (3000 samples in).
CFG = SimConfig(duration_s=120.0, sequence_start=2**32 - 3000, seed=3)
ALL_FAULTS = FaultSpec(corrupt=3, drop=3, duplicate=2, garbage_bytes=17, truncate_last=True,
                       other_type=2, invalid_status=2, nan=2, bit_failed=2, resync=3, seed=7)


@pytest.fixture(scope="module")
def record():
    rec, _ = simulate_record(CFG)
    return rec


def _key(f: dict) -> tuple:
    return (f["kind"], f["offset"], f["seq_first"], f["seq_last"], f["count"])


def test_crc32_rows_equals_zlib() -> None:
    rng = np.random.default_rng(0)
    rows = rng.integers(0, 256, (500, 48), dtype=np.uint8)
    expected = np.array([zlib.crc32(r.tobytes()) for r in rows], dtype=np.uint32)
    np.testing.assert_array_equal(crc32_rows(rows.view("<u4")), expected)
    # as ingest calls it: the first 12 words of 13-word frame rows (a strided view), and none
    frames = np.concatenate([rows, rng.integers(0, 256, (500, 4), dtype=np.uint8)], axis=1)
    np.testing.assert_array_equal(crc32_rows(frames.view("<u4")[:, :12]), expected)
    assert crc32_rows(np.zeros((0, 12), "<u4")).shape == (0,)


@pytest.mark.parametrize("seed", [7, 11, 12])
def test_injected_faults_reported_exactly(record, seed: int) -> None:
    spec = FaultSpec(**{**ALL_FAULTS.__dict__, "seed": seed})
    raw, injected = encode_bin(record, spec)
    assert {f["kind"] for f in injected} >= {"crc_error", "gap", "duplicate", "resync",
                                              "other_frame_type", "invalid_status", "bad_value",
                                              "bit_failed", "garbage", "truncated"}
    rec, diag = decode_binary(raw, name="x.bin")
    got = [(f.kind, f.offset, f.seq_first, f.seq_last, f.count) for f in diag.faults]
    assert got == [_key(f) for f in injected]
    gaps = [f for f in injected if f["kind"] == "gap"]
    assert diag.gaps == len(gaps)
    assert diag.samples_missing == sum(f["count"] for f in gaps)
    assert diag.duplicates_dropped == spec.duplicate
    assert diag.frames_corrupted == spec.corrupt
    assert diag.resyncs == spec.resync


def test_valid_frames_recovered_to_float32(record) -> None:
    raw, injected = encode_bin(record, ALL_FAULTS)
    rec, _ = decode_binary(raw)
    lost = set()
    for f in injected:
        if f["kind"] in ("gap", "crc_error", "bad_value", "truncated"):
            lost.update(range(f["seq_first"], f["seq_last"] + 1))
    expect = np.array([s not in lost for s in record.sequence])
    np.testing.assert_array_equal(rec.sequence, record.sequence[expect])
    # the wire carries float32: the decoded value is exactly the float32 of the simulated one
    np.testing.assert_array_equal(rec.dtheta_rad, record.dtheta_rad[expect].astype(np.float32))
    np.testing.assert_array_equal(rec.dv_mps, record.dv_mps[expect].astype(np.float32))
    # unit time on the wire is whole microseconds: within 0.5 us of the simulated time
    np.testing.assert_allclose(rec.time_s, record.time_s[expect], rtol=0, atol=0.5e-6 + 1e-12)
    # temperature is 0.01 deg C counts: within half a count
    np.testing.assert_allclose(rec.temperature_c, record.temperature_c[expect], atol=0.005 + 1e-9)
    assert rec.period_s == pytest.approx(0.01, abs=0)
    # status: the injected spans, all-valid elsewhere
    bad = set()
    for f in injected:
        if f["kind"] in ("invalid_status", "bit_failed"):
            bad.update(range(f["seq_first"], f["seq_last"] + 1))
    ok = np.array([s not in bad for s in rec.sequence])
    assert np.all(rec.status[ok] == STATUS_ALL_VALID)
    assert np.all(rec.status[~ok] != STATUS_ALL_VALID)


def _frames(n: int = 50):
    rec, _ = simulate_record(SimConfig(duration_s=n / 100.0))
    return record_to_frames(rec)


def test_non_exact_repeat_and_time_jump_reported() -> None:
    fr = _frames()
    repeat = fr[10].copy()
    repeat["dtheta_rad"][0] += 1e-6  # same sequence number, other content
    fr["time_us"][30:] += 3000  # unit time jumps 3 ms (0.3 period) with no sequence jump
    frames = np.concatenate([fr[:11], [repeat], fr[11:]])
    fill_crc(frames)
    rec, diag = decode_binary(frames.tobytes())
    kinds = [(f.kind, f.offset, f.seq_first) for f in diag.faults]
    assert kinds == [("duplicate", 11 * FRAME_SIZE, 10), ("time_jump", 31 * FRAME_SIZE, 29)]
    assert "different content" in diag.faults[0].message
    assert diag.duplicates_dropped == 0  # not an exact duplicate
    assert len(rec) == 50
    assert rec.dtheta_rad[10, 0] == float(fr["dtheta_rad"][10, 0])  # first one kept


def test_period_is_the_mean_whole_microsecond_step_near_the_median() -> None:
    # 75 Hz on a clock of whole microseconds: 13,333 and 13,334 us, two to one.
    assert mean_clock_step_us(Counter({13_333: 2000, 13_334: 1000})) == pytest.approx(
        1e6 / 75.0, rel=1e-12)
    # A jump and jitter beyond 1 us of the median do not move it; a whole-us period is exact.
    assert mean_clock_step_us(Counter({10_000: 5000, 10_003: 40, 13_000: 1, 7_000: 1})) == 10_000
    assert mean_clock_step_us(Counter({2_500: 7})) == 2_500


@pytest.mark.parametrize("rate_hz", [75.0, 333.0, 400.0])
def test_period_of_a_rate_that_is_not_whole_microseconds(rate_hz: float) -> None:
    # The simulator stamps each frame with its time rounded to the microsecond: over N steps
    # the mean step is the period to within 1 us / N (here 1/3000 us), where the most common
    # step alone was off by up to 0.5 us (13,333 us: 75.0019 Hz). A time jump of 0.2 period,
    # reported or not, stays out of it.
    n = int(rate_hz * 10) + 1
    rec, _ = simulate_record(SimConfig(duration_s=n / rate_hz, rate_hz=rate_hz, seed=2))
    fr = record_to_frames(rec)
    fr["time_us"][n // 2:] += int(0.2 * 1e6 / rate_hz)
    fill_crc(fr)
    out, _ = decode_binary(fr.tobytes())
    assert abs(out.period_s * 1e6 - 1e6 / rate_hz) <= 1.0 / (n - 2)


def test_dropped_bytes_inside_a_frame_give_crc_error_and_resync() -> None:
    fr = _frames()
    fill_crc(fr)
    raw = bytearray(fr.tobytes())
    del raw[20 * FRAME_SIZE + 30 : 20 * FRAME_SIZE + 40]  # 10 bytes lost from frame 20
    rec, diag = decode_binary(bytes(raw))
    got = [(f.kind, f.offset, f.seq_first, f.count) for f in diag.faults]
    # the frame's candidate covers its 42 remaining bytes and 10 of the next frame's, which
    # starts at 20*52+42: nothing is left over, so no separate resync; the sample is lost once
    assert got == [("crc_error", 20 * FRAME_SIZE, 20, 1)]
    assert len(rec) == 49 and 20 not in rec.sequence


def test_every_crc_failing_is_an_error() -> None:
    fr = _frames()
    fill_crc(fr)
    fr["crc32"] ^= np.uint32(1)
    with pytest.raises(DumpFormatError, match=r"x\.bin: no valid frame .* 50 frame\(s\) failed"):
        decode_binary(fr.tobytes(), name="x.bin")


def test_empty_and_random_bytes_are_errors() -> None:
    with pytest.raises(DumpFormatError, match="empty file"):
        decode_binary(b"", name="e.bin")
    junk = np.random.default_rng(1).integers(0, 256, 100_000, dtype=np.uint8)
    junk[::1000] = 0xAA
    junk[1::1000] = 0x44  # plenty of false syncs, none with a valid CRC
    with pytest.raises(DumpFormatError, match="no valid frame"):
        decode_binary(junk.tobytes(), name="r.bin")
