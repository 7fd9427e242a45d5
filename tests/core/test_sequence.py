"""The one unwrap rule of the unit's u32 sequence counter, on closed cases, and that both the
binary decoder and the archive reader follow it."""

from __future__ import annotations

import numpy as np
from support.robust_frames import make_frames

from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive.reader import read_imu_record
from pipeline.archive.writer import ArchiveWriter
from pipeline.core.sequence import SEQUENCE_MODULUS, sequence_after, unwrap_sequence
from pipeline.core.vocabulary import IMU_DATA_TOPIC, FaultKind
from pipeline.ingest.binary import decode_binary

M = SEQUENCE_MODULUS  # 2^32


def test_a_wrap_is_one_step_forward():
    raw = np.array([M - 2, M - 1, 0, 1], np.uint32)
    np.testing.assert_array_equal(unwrap_sequence(raw), [M - 2, M - 1, M, M + 1])


def test_a_small_backward_step_stays_backward_also_across_the_wrap():
    # 0 -> 2^32 - 1 is one step back, not 2^32 - 1 steps forward; the counter then goes on
    raw = np.array([M - 1, 0, M - 1, 0, 1], np.uint32)
    np.testing.assert_array_equal(unwrap_sequence(raw), [M - 1, M, M - 1, M, M + 1])
    np.testing.assert_array_equal(unwrap_sequence(np.array([5, 6, 4, 7], np.uint32)),
                                  [5, 6, 4, 7])


def test_forward_jumps_below_half_the_counter_are_forward():
    # the largest forward jump read as forward is 2^31 - 1 (248 days at 100 Hz); 2^31 and
    # more are read as the backward step they are congruent to
    raw = np.array([10, 10 + 2**31 - 1, 10], np.uint32)
    np.testing.assert_array_equal(unwrap_sequence(raw), [10, 10 + 2**31 - 1, 10])
    np.testing.assert_array_equal(unwrap_sequence(np.array([10, 10 + 2**31], np.uint32)),
                                  [10, 10 - 2**31])


def test_several_wraps_and_nothing():
    seq = np.arange(0, 3 * M, 2**30, dtype=np.int64) + 7
    np.testing.assert_array_equal(unwrap_sequence((seq % M).astype(np.uint32)), seq)
    assert unwrap_sequence(np.zeros(0, np.uint32)).size == 0


def test_sequence_after_a_reference():
    assert int(sequence_after(M - 1, 0)) == M  # the frame after the last before the wrap
    assert int(sequence_after(M + 5, 3)) == 2 * M + 3  # known to come after: forward only
    assert int(sequence_after(7, 7)) == 7


def test_decoder_reads_a_repeat_across_the_wrap_as_a_repeat():
    seq = np.array([M - 2, M - 1, M, M - 1, M + 1], np.int64)
    dth = np.arange(15, dtype=float).reshape(5, 3) * 1e-6  # every frame's content differs
    frames = make_frames(seq, dth, np.zeros((5, 3)))
    record, diag = decode_binary(frames.tobytes())
    np.testing.assert_array_equal(record.sequence, [M - 2, M - 1, M, M + 1])
    assert [f.kind for f in diag.faults] == [FaultKind.DUPLICATE] and diag.gaps == 0


def test_reader_unwraps_with_the_same_rule(tmp_path):
    seq = np.array([M - 2, M - 1, M, M - 1, M + 1], np.int64)
    t = (np.arange(1, 6) * 10_000_000).astype(np.int64)
    out = tmp_path / "wrap.mcap"
    with ArchiveWriter(out) as w:
        w.write_messages(IMU_DATA_TOPIC, sch.IMU, t,
                         codec.encode_imu(t, np.zeros((5, 3)), np.zeros((5, 3))), sequence=seq)
    record, _ = read_imu_record(out)
    np.testing.assert_array_equal(record.sequence, seq)
