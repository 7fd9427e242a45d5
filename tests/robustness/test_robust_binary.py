"""Property-based tests of the binary frame decoder on hostile input (issue 8).

Properties:

* any byte string: the decoder (and the whole dump detection + decoding path) terminates and
  raises nothing but PipelineError;
* valid frames embedded in arbitrary junk are all recovered, bit for bit;
* a valid stream after random corruption (flipped bits, inserted and deleted bytes, repeated
  blocks, a truncated tail) gives back exactly the frames no corruption touched, minus only
  those the format's rules drop (a repeat of a sequence number already held, or a sequence going
  back past the newest kept one), each of which is reported at its byte offset; every lost
  sequence number between the first and last kept frames is reported as a gap or a CRC error.

CRC-32 detects every error of up to 3 bits in a 52-byte frame and lets a random corruption pass
with probability 2^-32, so "a touched frame is never accepted" holds for every example
hypothesis can draw here; the tests treat an accepted touched frame as a failure.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support.robust_frames import make_frames

from pipeline.core.errors import DumpFormatError, PipelineError
from pipeline.ingest.binary import decode_frames
from pipeline.ingest.dumpformat import FRAME_SIZE
from pipeline.ingest.stage import decode_dump

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# Byte soup biased towards things that look like frames: sync, sync + header, whole headers.
_PIECES = st.one_of(
    st.binary(max_size=60),
    st.just(b"\xaa\x44"),
    st.just(b"\xaa\x44\x01\x01"),
    st.binary(min_size=48, max_size=48).map(lambda b: b"\xaa\x44\x01\x01" + b),
    st.just(b"\xaa\x44\x02\x01" + bytes(48)),
)
SOUP = st.lists(_PIECES, max_size=30).map(b"".join)


def _decode_or_error(raw: bytes):
    try:
        return decode_frames(raw, name="fuzz.bin")
    except DumpFormatError as exc:
        assert "fuzz.bin" in str(exc)
        return None


@SETTINGS
@given(raw=st.one_of(st.binary(max_size=3000), SOUP))
def test_any_bytes_give_a_record_or_a_pipeline_error(raw: bytes) -> None:
    out = _decode_or_error(raw)
    if out is not None:
        rec = out.record
        assert len(rec) >= 1
        assert np.isfinite(rec.dtheta_rad).all() and np.isfinite(rec.dv_mps).all()
        assert (np.diff(rec.sequence) > 0).all()
    try:
        decode_dump(raw, "fuzz.dump")  # detection may pick text or PSINS for text-like bytes
    except PipelineError:
        pass


# --- valid frames in junk --------------------------------------------------------------------

F32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


@st.composite
def frames_in_junk(draw):
    k = draw(st.integers(1, 8))
    s0 = draw(st.sampled_from([0, 5, 2**32 - 4, 2**31]))
    steps = draw(st.lists(st.integers(1, 4), min_size=k - 1, max_size=k - 1))
    seq = s0 + np.concatenate([[0], np.cumsum(steps, dtype=np.int64)]).astype(np.int64)
    vals = np.array(draw(st.lists(F32, min_size=6 * k, max_size=6 * k)), dtype=np.float32)
    vals = vals.reshape(k, 6)
    status = np.array(draw(st.lists(st.integers(0, 0xFFFF), min_size=k, max_size=k)), np.uint16)
    temp = np.array(draw(st.lists(st.integers(-32768, 32767), min_size=k, max_size=k)), np.int16)
    frames = make_frames(seq, vals[:, :3], vals[:, 3:], status=status, temperature_centi_c=temp)
    junk = draw(st.lists(SOUP, min_size=k + 1, max_size=k + 1))
    raw = bytearray(junk[0])
    for i in range(k):
        raw += frames[i : i + 1].tobytes() + junk[i + 1]
    return bytes(raw), frames, seq


@SETTINGS
@given(case=frames_in_junk())
def test_every_embedded_valid_frame_is_recovered_exactly(case) -> None:
    raw, frames, seq = case
    out = decode_frames(raw, name="junk.bin")
    rec = out.record
    np.testing.assert_array_equal(rec.sequence, seq)
    # float32 on the wire -> float64 in the record: exact, so compare bit for bit
    np.testing.assert_array_equal(rec.dtheta_rad, frames["dtheta_rad"].astype(np.float64))
    np.testing.assert_array_equal(rec.dv_mps, frames["dv_mps"].astype(np.float64))
    np.testing.assert_array_equal(rec.status, frames["status"])
    np.testing.assert_array_equal(rec.temperature_c, frames["temperature_centi_c"] * 0.01)
    np.testing.assert_array_equal(rec.time_s, frames["time_us"] * 1e-6)
    # the sample offsets point at the frames
    for off, fr in zip(out.sample_offset.tolist(), frames, strict=True):
        assert raw[off : off + FRAME_SIZE] == fr.tobytes()
    kinds = {f.kind for f in out.diagnostics.faults}
    assert not kinds & {"duplicate", "time_jump", "bad_value"}


# --- corrupted valid stream ------------------------------------------------------------------


@st.composite
def corrupted_stream(draw):
    """A valid stream's frames, sequence numbers, the corrupted bytes and the corruptions."""
    n = draw(st.integers(3, 30))
    s0 = draw(st.sampled_from([0, 1000, 2**32 - 7]))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    seq = s0 + np.arange(n, dtype=np.int64)
    frames = make_frames(seq, rng.normal(0, 1e-6, (n, 3)), rng.normal(0, 0.1, (n, 3)))
    data = np.frombuffer(frames.tobytes(), dtype=np.uint8).copy()
    ops = []
    for _ in range(draw(st.integers(1, 6))):
        kind = draw(st.sampled_from(["flip", "insert", "delete", "repeat"]))
        size = data.size
        if size == 0:
            break
        p = draw(st.integers(0, size - 1))
        if kind == "flip":
            data[p] ^= np.uint8(1 << draw(st.integers(0, 7)))
        elif kind == "insert":
            ins = np.frombuffer(draw(st.binary(min_size=1, max_size=60)), dtype=np.uint8)
            data = np.concatenate([data[:p], ins, data[p:]])
        elif kind == "delete":
            m = draw(st.integers(1, 60))
            data = np.concatenate([data[:p], data[p + m :]])
        else:  # a block sent again later: copy [p, p+m) to a position at or after its end
            m = draw(st.integers(1, 200))
            end = min(size, p + m)
            q = draw(st.integers(end, size))
            data = np.concatenate([data[:q], data[p:end], data[q:]])
        ops.append(kind)
    if draw(st.booleans()) and data.size > 1:
        keep = draw(st.integers(1, data.size - 1))
        data = data[:keep]
        ops.append("truncate")
    return frames, seq, data.tobytes(), ops


def _untouched_occurrences(raw: bytes, frames: np.ndarray) -> list[tuple[int, int]]:
    """(output offset, frame index) of every place an original frame survives byte for byte
    (found by content, so a bit flipped twice counts as untouched, as it is)."""
    index = {frames[k : k + 1].tobytes(): k for k in range(len(frames))}
    out = []
    data = np.frombuffer(raw, dtype=np.uint8)
    end = 0
    for p in np.flatnonzero((data[:-1] == 0xAA) & (data[1:] == 0x44)).tolist():
        k = index.get(raw[p : p + FRAME_SIZE])
        # Two intact frames can share bytes: deleting the last byte of a frame whose CRC ends
        # in 0xAA leaves it whole, borrowing the next frame's sync. Only one of them was really
        # received; the format's earliest-first rule keeps the first.
        if k is not None and p >= end:
            out.append((p, k))
            end = p + FRAME_SIZE
    return out


@SETTINGS
@given(case=corrupted_stream())
def test_corruption_keeps_untouched_frames_and_reports_the_rest(case) -> None:
    frames, seq, raw, ops = case
    occ = _untouched_occurrences(raw, frames)
    if not occ:
        # Nothing left (every frame deleted) is an empty dump, said so; bytes without one
        # whole valid frame are "no valid frame".
        expect = "empty file" if not raw else "no valid frame"
        with pytest.raises(DumpFormatError, match=expect):
            decode_frames(raw, name="c.bin")
        return
    out = decode_frames(raw, name="c.bin")
    diag = out.diagnostics
    fault_at = {(f.offset, f.kind) for f in diag.faults}

    # The format's rules applied to the untouched frames in file order give the expected record:
    # a repeat of a sequence number seen before is a duplicate; a first occurrence is kept unless
    # it goes back past the newest kept one (out of order).
    kept, seen, newest = [], set(), None
    for p, k in occ:
        s = int(seq[k])
        if s in seen:
            assert (p, "duplicate") in fault_at, f"repeat at byte {p} not reported ({ops})"
        elif newest is not None and s < newest:
            assert (p, "time_jump") in fault_at, f"out-of-order frame at {p} not reported ({ops})"
        else:
            kept.append((p, k))
            newest = s
        seen.add(s)
    idx = np.array([k for _, k in kept])
    np.testing.assert_array_equal(out.sample_offset, [p for p, _ in kept], err_msg=str(ops))
    np.testing.assert_array_equal(out.record.sequence, seq[idx], err_msg=str(ops))
    np.testing.assert_array_equal(out.record.dtheta_rad, frames["dtheta_rad"][idx])
    np.testing.assert_array_equal(out.record.dv_mps, frames["dv_mps"][idx])

    # every sequence number lost between the first and last kept frame is reported
    got = set(out.record.sequence.tolist())
    covered: set[int] = set()
    for f in diag.faults:
        if f.kind in ("gap", "crc_error") and f.seq_first is not None:
            covered.update(range(f.seq_first, f.seq_last + 1))
    lo, hi = int(out.record.sequence[0]), int(out.record.sequence[-1])
    lost = set(range(lo, hi + 1)) - got
    assert lost <= covered, f"lost {sorted(lost - covered)} unreported ({ops})"
    # no fault claims a sequence number that was kept
    assert not covered & got, f"{sorted(covered & got)} both kept and reported lost ({ops})"
    # anything that is not exactly the kept frames back to back is reported somehow
    clean = b"".join(frames[k : k + 1].tobytes() for k in idx)
    if raw != clean:
        assert diag.faults, f"corrupted stream without a fault ({ops})"
