"""Fast reader against the mcap-library path; ImuRecord reconstruction; damaged inputs."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory
from support.archive_samples import N_IMU, RATE_HZ

from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive.reader import ArchiveReader, read_imu_record
from pipeline.archive.writer import ArchiveWriter
from pipeline.core.errors import ArchiveError
from pipeline.core.vocabulary import IMU_DATA_TOPIC


def _library_imu(path):
    """The straightforward path: mcap iter_decoded_messages + mcap-ros2-support decoding."""
    log, seq, rows = [], [], []
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _s, _c, m, d in reader.iter_decoded_messages(topics=["/imu/data"]):
            log.append(m.log_time)
            seq.append(m.sequence)
            w, a = d.angular_velocity, d.linear_acceleration
            rows.append((w.x, w.y, w.z, a.x, a.y, a.z))
    return np.array(log), np.array(seq), np.array(rows)


def test_read_imu_equals_the_mcap_library_path(sample_archive):
    imu = ArchiveReader(sample_archive.path).read_imu()
    log, seq, rows = _library_imu(sample_archive.path)
    np.testing.assert_array_equal(imu["log_time_ns"], log)
    np.testing.assert_array_equal(imu["stamp_ns"], log)
    np.testing.assert_array_equal(imu["sequence"], seq)
    assert imu["sequence"].dtype == np.uint32
    np.testing.assert_array_equal(imu["angular_velocity_radps"], rows[:, :3])
    np.testing.assert_array_equal(imu["linear_acceleration_mps2"], rows[:, 3:])


def test_topics_and_read_topic(sample_archive):
    r = ArchiveReader(sample_archive.path)
    assert r.topics() == {
        "/imu/data": (sch.IMU, N_IMU),
        "/imu/temperature": (sch.TEMPERATURE, N_IMU // 100),
        "/imu/status": (sch.IMU_STATUS, 2),
        "/ingest/log": (sch.LOG, 3),
    }
    logs = r.read_topic("/ingest/log")
    assert logs["function"] == [e["function"] for e in sample_archive.logs]
    assert logs["msg"] == [e["msg"] for e in sample_archive.logs]
    np.testing.assert_array_equal(logs["log_time_ns"], [e["t"] for e in sample_archive.logs])
    temp = r.read_topic("/imu/temperature")
    np.testing.assert_allclose(temp["temperature"], 30.0 + 0.01 * np.arange(N_IMU // 100))
    assert r.time_span_ns() == (sample_archive.log_time_ns[0], sample_archive.log_time_ns[-1])


def test_read_imu_record_gives_increments_sequence_and_status(sample_archive):
    record, session = read_imu_record(sample_archive.path)
    assert session.rate_hz == RATE_HZ and session.serial == "0173"
    assert record.period_s == 1.0 / RATE_HZ
    # increments = mean rate * period; the stored rates are exact float64, so this is exact
    np.testing.assert_array_equal(record.dtheta_rad, sample_archive.gyro_radps * 0.01)
    np.testing.assert_array_equal(record.dv_mps, sample_archive.accel_mps2 * 0.01)
    # the u32 counter wrapped at sample 1000; unwrapped it is the unit's int64 sequence
    np.testing.assert_array_equal(record.sequence, sample_archive.sequence)
    # unit time = log time in s (no start_utc): 0.01 s steps, a 6-period jump at the gap
    np.testing.assert_allclose(np.diff(record.time_s)[[0, 1999]], [0.01, 0.06], atol=1e-12)
    # status spans: all valid for the first 1500 samples, then BIT failed (bit 8) as well
    assert (record.status[:1500] == 63).all() and (record.status[1500:] == 63 | 256).all()
    # temperature from the 1 Hz means, interpolated on sample times (first/last held)
    assert record.temperature_c[0] == 30.0 and record.temperature_c[-1] == pytest.approx(30.29)


def test_period_from_median_step_without_rate_hz(tmp_path):
    out = tmp_path / "norate.mcap"
    t = np.cumsum(np.r_[5_000_000, np.full(99, 5_000_000), 20_000_000])  # 200 Hz, one gap
    with ArchiveWriter(out) as w:
        w.write_messages(
            "/imu/data", sch.IMU, t, codec.encode_imu(t, np.ones((101, 3)), np.ones((101, 3)))
        )
    record, _ = read_imu_record(out)
    assert record.period_s == pytest.approx(0.005, rel=1e-12)
    np.testing.assert_allclose(record.dtheta_rad, 0.005)


# --- damaged and foreign inputs ------------------------------------------------------------


def test_not_mcap(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"\xaaD\x01\x01" + bytes(200))
    with pytest.raises(ArchiveError, match=r"x\.mcap: not an MCAP file"):
        ArchiveReader(p)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(ArchiveError, match="not an MCAP file"):
        ArchiveReader(empty)
    with pytest.raises(ArchiveError, match="cannot read"):
        ArchiveReader(tmp_path / "missing.mcap")


def test_truncated(sample_archive, tmp_path):
    data = sample_archive.path.read_bytes()
    for cut in (len(data) - 1, len(data) // 2, 20):
        p = tmp_path / f"cut{cut}.mcap"
        p.write_bytes(data[:cut])
        with pytest.raises(ArchiveError, match="truncated"):
            ArchiveReader(p)


def test_damaged_chunk(sample_archive, tmp_path):
    data = bytearray(sample_archive.path.read_bytes())
    r = ArchiveReader(sample_archive.path)
    ci = r._chunks_of(r._channel_id("/imu/data"))[1]
    mid = ci.chunk_start_offset + ci.chunk_length // 2
    data[mid : mid + 64] = bytes(64)  # zero 64 bytes of compressed data
    p = tmp_path / "bad.mcap"
    p.write_bytes(bytes(data))
    with pytest.raises(ArchiveError, match=rf"chunk at byte {ci.chunk_start_offset}"):
        ArchiveReader(p).read_imu()


def test_no_imu_channel_or_wrong_schema(tmp_path):
    p = tmp_path / "noimu.mcap"
    t = np.arange(1, 4) * 10**7
    with ArchiveWriter(p) as w:
        w.write_messages(
            "/imu/temperature", sch.TEMPERATURE, t, codec.encode_temperature(t, np.ones(3))
        )
    with pytest.raises(ArchiveError, match=r"no channel /imu/data \(channels: /imu/temperature\)"):
        ArchiveReader(p).read_imu()
    q = tmp_path / "wrong.mcap"
    with ArchiveWriter(q) as w:
        w.write_messages(
            "/imu/data", sch.VECTOR3_STAMPED, t, codec.encode_vector3_stamped(t, np.ones((3, 3)))
        )
    with pytest.raises(
        ArchiveError, match="/imu/data has schema 'geometry_msgs/msg/Vector3Stamped'"
    ):
        read_imu_record(q)


def test_unordered_or_repeated_times(tmp_path):
    p = tmp_path / "dup.mcap"
    t = np.array([10, 20, 20, 30]) * 10**7
    with ArchiveWriter(p) as w:
        w.write_messages(
            "/imu/data", sch.IMU, t, codec.encode_imu(t, np.ones((4, 3)), np.ones((4, 3)))
        )
    with pytest.raises(ArchiveError, match="not strictly increasing at message 2"):
        ArchiveReader(p).read_imu()
    # two calls whose chunks interleave in time: the second starts before the first ends
    q = tmp_path / "interleaved.mcap"
    a, b = np.array([10, 30]) * 10**7, np.array([20, 40]) * 10**7
    with ArchiveWriter(q) as w:
        for t in (a, b):
            w.write_messages(
                "/imu/data", sch.IMU, t, codec.encode_imu(t, np.ones((2, 3)), np.ones((2, 3)))
            )
    with pytest.raises(ArchiveError, match="not strictly increasing"):
        ArchiveReader(q).read_imu()


def _corrupt_crc_field(sample_archive, tmp_path):
    """A copy of the archive whose second /imu/data chunk header carries a wrong CRC."""
    data = bytearray(sample_archive.path.read_bytes())
    r = ArchiveReader(sample_archive.path)
    ci = r._chunks_of(r._channel_id("/imu/data"))[1]
    at = ci.chunk_start_offset + 1 + 8 + 8 + 8 + 8  # opcode, length, start, end, size -> crc
    (crc,) = struct.unpack_from("<I", data, at)
    struct.pack_into("<I", data, at, crc ^ 0x1)
    p = tmp_path / "badcrc.mcap"
    p.write_bytes(bytes(data))
    return p, ci


def test_chunk_crc_mismatch_names_file_chunk_and_check(sample_archive, tmp_path):
    p, ci = _corrupt_crc_field(sample_archive, tmp_path)
    with pytest.raises(
        ArchiveError, match=rf"badcrc\.mcap: chunk at byte {ci.chunk_start_offset}: CRC mismatch"
    ):
        ArchiveReader(p).read_imu()
    with pytest.raises(ArchiveError, match="CRC mismatch"):
        ArchiveReader(p).read_topic("/imu/data")


def test_a_flipped_byte_in_an_uncompressed_chunk_is_caught_by_its_crc(tmp_path):
    """Uncompressed chunks (the mcap library's Writer without compression) have no zstd frame
    to fail: only the CRC tells a flipped payload bit from a real sample."""
    n = 500
    t = np.arange(1, n + 1, dtype=np.int64) * 10_000_000
    payloads = codec.encode_imu(t, np.full((n, 3), 1e-4), np.tile([0.0, 0.0, 9.8], (n, 1)))
    p = tmp_path / "plain.mcap"
    with open(p, "wb") as fh:
        w = Writer(fh, compression=CompressionType.NONE)
        w.start(profile="ros2", library="test")
        sid = w.register_schema(sch.IMU, sch.SCHEMA_ENCODING, sch.schema_text(sch.IMU).encode())
        cid = w.register_channel(IMU_DATA_TOPIC, sch.MESSAGE_ENCODING, sid)
        for i in range(n):
            w.add_message(cid, int(t[i]), bytes(payloads[i]), int(t[i]), sequence=i)
        w.finish()
    good = ArchiveReader(p).read_imu()
    np.testing.assert_array_equal(good["log_time_ns"], t)
    data = bytearray(p.read_bytes())
    ci = ArchiveReader(p).summary.chunk_indexes[0]
    flip = ci.chunk_start_offset + ci.chunk_length // 2
    data[flip] ^= 0x10  # one bit of one sample's payload
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(ArchiveError, match=rf"chunk at byte {ci.chunk_start_offset}: CRC"):
        ArchiveReader(bad).read_imu()


def test_metadata_and_attachments_are_the_mcap_librarys(sample_archive):
    r = ArchiveReader(sample_archive.path)
    with open(sample_archive.path, "rb") as fh:
        reader = make_reader(fh)
        meta = [(m.name, m.metadata) for m in reader.iter_metadata()]
        atts = [(a.name, a.media_type, a.data) for a in reader.iter_attachments()]
    assert r.metadata_records() == meta and meta
    assert [(a.name, a.media_type, a.data) for a in r.attachments()] == atts and atts


@pytest.mark.parametrize("min_samples", [0, 1, 250, 10**9])
def test_iter_imu_blocks_are_the_record_in_order(tmp_path, min_samples):
    # Small chunks (2 kB: 7 messages each) so the 1000 messages span many; the blocks,
    # concatenated, are read_imu's columns exactly, and every block but the last holds at
    # least min_samples messages (whole chunks: at most one chunk more).
    p = tmp_path / "small-chunks.mcap"
    t = (np.arange(1000, dtype=np.int64) + 1) * 10**7
    gyro = np.random.default_rng(0).normal(size=(1000, 3))
    with ArchiveWriter(p, chunk_size=2048) as w:
        w.write_messages("/imu/data", sch.IMU, t, codec.encode_imu(t, gyro, -gyro))
    reader = ArchiveReader(p)
    assert len(reader.summary.chunk_indexes) > 100
    blocks = list(reader.iter_imu(min_samples))
    whole = reader.read_imu()
    for key, col in whole.items():
        np.testing.assert_array_equal(np.concatenate([b[key] for b in blocks]), col)
    per_chunk = max(len(b["log_time_ns"]) for b in reader.iter_imu(0))
    for b in blocks[:-1]:
        assert min_samples <= len(b["log_time_ns"]) < max(min_samples, 1) + per_chunk
    np.testing.assert_array_equal(whole["angular_velocity_radps"], gyro)
