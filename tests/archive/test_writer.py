"""The writer's files read back with the mcap library alone, with Rerun's MCAP tools, and copied."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from support.archive_samples import N_IMU, write_sample_archive

from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive.reader import ArchiveReader
from pipeline.archive.writer import ArchiveWriter
from pipeline.core.errors import PipelineError

RERUN = Path(sys.executable).with_name("rerun")


def _mcap_messages(path, topic):
    # validate_crcs: the library checks every chunk CRC our chunk writer computed
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        return list(reader.iter_decoded_messages(topics=[topic]))


def test_mcap_library_reads_the_same_values_and_sequence(sample_archive):
    t = sample_archive
    msgs = _mcap_messages(t.path, "/imu/data")
    assert len(msgs) == N_IMU
    assert [m.schema.name for m in msgs[:1]] == [sch.IMU]
    assert all(m.channel.message_encoding == "cdr" for m in msgs[:1])
    log = np.array([m.message.log_time for m in msgs])
    seq = np.array([m.message.sequence for m in msgs])
    gyro = np.array(
        [
            [d.angular_velocity.x, d.angular_velocity.y, d.angular_velocity.z]
            for d in (m.decoded_message for m in msgs)
        ]
    )
    accel = np.array(
        [
            [d.linear_acceleration.x, d.linear_acceleration.y, d.linear_acceleration.z]
            for d in (m.decoded_message for m in msgs)
        ]
    )
    np.testing.assert_array_equal(log, t.log_time_ns)
    # the MCAP sequence is the unit's u32 counter: it wraps from 2^32 - 1 to 0 at sample 1000
    np.testing.assert_array_equal(seq, t.sequence % 2**32)
    assert seq[999] == 2**32 - 1 and seq[1000] == 0
    np.testing.assert_array_equal(gyro, t.gyro_radps)  # float64 through CDR: exact
    np.testing.assert_array_equal(accel, t.accel_mps2)
    first = msgs[0].decoded_message
    assert first.orientation_covariance[0] == -1.0  # orientation unknown
    assert first.header.frame_id == sch.FRAME_BODY
    stamp = first.header.stamp.sec * 10**9 + first.header.stamp.nanosec
    assert stamp == t.log_time_ns[0]

    logs = _mcap_messages(t.path, "/ingest/log")
    assert [(m.decoded_message.function, m.decoded_message.msg) for m in logs] == [
        (e["function"], e["msg"]) for e in t.logs
    ]
    status = _mcap_messages(t.path, "/imu/status")
    assert [m.decoded_message.status for m in status] == [63, 63 | 256]


def test_summary_statistics_and_chunk_order(sample_archive):
    with open(sample_archive.path, "rb") as fh:
        reader = make_reader(fh)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    stats = summary.statistics
    ids = {ch.topic: cid for cid, ch in summary.channels.items()}
    assert stats.channel_message_counts[ids["/imu/data"]] == N_IMU
    assert stats.channel_message_counts[ids["/imu/temperature"]] == N_IMU // 100
    assert stats.message_count == N_IMU + N_IMU // 100 + 2 + 3
    assert stats.message_start_time == int(sample_archive.log_time_ns[0])
    assert stats.message_end_time == int(sample_archive.log_time_ns[-1])
    assert stats.chunk_count == len(summary.chunk_indexes) > 4  # 64 KiB chunks: several for IMU
    assert all(ci.compression == "lz4" for ci in summary.chunk_indexes)
    assert (stats.metadata_count, stats.attachment_count) == (2, 2)
    assert {s.name for s in summary.schemas.values()} == {
        sch.IMU,
        sch.TEMPERATURE,
        sch.IMU_STATUS,
        sch.LOG,
    }


def test_metadata_and_attachments_round_trip_byte_for_byte(sample_archive):
    t = sample_archive
    with open(t.path, "rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        atts = {a.name: (a.media_type, a.data, a.log_time) for a in reader.iter_attachments()}
    assert meta == t.metadata
    assert atts == {name: (media, data, 5) for name, (media, data) in t.attachments.items()}
    ours = ArchiveReader(t.path)
    assert ours.metadata() == t.metadata
    assert {a.name: a.data for a in ours.attachments()} == {
        k: v[1] for k, v in t.attachments.items()
    }


@pytest.mark.skipif(not RERUN.exists(), reason="rerun CLI not in the venv")
def test_rerun_mcap_check_passes(sample_archive):
    run = subprocess.run(
        [str(RERUN), "mcap", "check", "--full", str(sample_archive.path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    for topic in ("/imu/data", "/imu/temperature", "/imu/status", "/ingest/log"):
        line = next(ln for ln in run.stdout.splitlines() if topic in ln.split())
        assert line.split()[0] == "ok", line


@pytest.mark.skipif(not RERUN.exists(), reason="rerun CLI not in the venv")
def test_rerun_mcap_convert_gives_gyroscope_and_accelerometer_series(sample_archive, tmp_path):
    import rerun.chunk as rrc

    rrd = tmp_path / "sample.rrd"
    run = subprocess.run(
        [str(RERUN), "mcap", "convert", str(sample_archive.path), "-o", str(rrd)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    names, times, values = None, [], []
    for chunk in rrc.RrdReader(rrd).stream().to_chunks():
        if str(chunk.entity_path) != "/imu/data":
            continue
        batch = chunk.to_record_batch()
        if "SeriesLines:names" in batch.schema.names:
            names = batch.column("SeriesLines:names").to_pylist()[0]
        if "Scalars:scalars" in batch.schema.names:
            times.append(np.array(batch.column("message_log_time").cast("int64")))
            values.append(np.array(batch.column("Scalars:scalars").to_pylist()))
    # Rerun's ROS 2 Imu importer: one 6-scalar row per message, gyro then accelerometer
    assert names == [
        "gyroscope/x",
        "gyroscope/y",
        "gyroscope/z",
        "accelerometer/x",
        "accelerometer/y",
        "accelerometer/z",
    ]
    t, v = np.concatenate(times), np.concatenate(values)
    order = np.argsort(t)
    np.testing.assert_array_equal(t[order], sample_archive.log_time_ns)
    np.testing.assert_array_equal(v[order, :3], sample_archive.gyro_radps)
    np.testing.assert_array_equal(v[order, 3:], sample_archive.accel_mps2)


def test_failed_write_leaves_no_file_and_existing_output_is_kept(tmp_path):
    out = tmp_path / "a.mcap"
    with pytest.raises(RuntimeError, match="boom"):
        with ArchiveWriter(out) as w:
            w.add_metadata("session", {"unit": "x"})
            raise RuntimeError("boom")
    assert not out.exists() and list(tmp_path.iterdir()) == []
    write_sample_archive(out)
    before = out.read_bytes()
    with pytest.raises(PipelineError, match="exists"):
        with ArchiveWriter(out):
            pass
    with pytest.raises(PipelineError, match="input"):
        with ArchiveWriter(out, overwrite=True, inputs=[out]):
            pass
    assert out.read_bytes() == before


def test_copy_from_keeps_every_channel_and_adds_derived_ones(sample_archive, tmp_path):
    out = tmp_path / "processed.mcap"
    t_est = sample_archive.log_time_ns[99::100]
    bias = np.tile([0.1, -0.2, 0.3], (len(t_est), 1))
    with ArchiveWriter(out) as w:
        w.copy_from(sample_archive.path)
        w.write_messages(
            "/estimate/direct/gyro_bias",
            sch.GYRO_BIAS_ESTIMATE,
            t_est,
            codec.encode_gyro_bias_estimate(
                t_est, bias, bias * 0.1, method="direct", window_start_s=0.0, window_end_s=30.0
            ),
        )
        w.add_metadata("gyro_bias.direct", {"x_dph": "0.1"})
    src, dst = ArchiveReader(sample_archive.path), ArchiveReader(out)
    topics = dst.topics()
    assert {k: v for k, v in topics.items() if k in src.topics()} == src.topics()
    assert topics["/estimate/direct/gyro_bias"] == (sch.GYRO_BIAS_ESTIMATE, len(t_est))
    for topic in src.topics():
        a, b = src.read_raw(topic), dst.read_raw(topic)
        np.testing.assert_array_equal(a.log_time_ns, b.log_time_ns)
        np.testing.assert_array_equal(a.sequence, b.sequence)
        assert [bytes(x) for x in a.data] == [bytes(x) for x in b.data]
    assert dst.metadata() == {**sample_archive.metadata, "gyro_bias.direct": {"x_dph": "0.1"}}
    assert [a.data for a in dst.attachments()] == [a.data for a in src.attachments()]
    est = dst.read_topic("/estimate/direct/gyro_bias")
    np.testing.assert_array_equal(est["bias_dph"], bias)
    assert est["method"] == "direct"
    # the copy is a valid MCAP for the library reader too
    assert len(_mcap_messages(out, "/imu/data")) == N_IMU


def test_copy_from_subset_reencodes_mixed_chunks(sample_archive, tmp_path):
    # an archive written by the mcap library's own writer: one chunk holds all channels
    from mcap_ros2.writer import Writer as Ros2Writer

    src = tmp_path / "lib.mcap"
    with open(src, "wb") as fh:
        lw = Ros2Writer(fh)
        s_vec = lw.register_msgdef(sch.VECTOR3_STAMPED, sch.schema_text(sch.VECTOR3_STAMPED))
        for i in range(50):
            for topic in ("/nav/free/velocity", "/nav/controlled/velocity"):
                lw.write_message(
                    topic,
                    s_vec,
                    {"header": {"frame_id": "enu"}, "vector": {"x": i, "y": -i, "z": 0.5}},
                    log_time=i * 100,
                    sequence=i,
                )
        lw.finish()
    out = tmp_path / "subset.mcap"
    with ArchiveWriter(out) as w:
        w.copy_from(src, topics=["/nav/controlled/velocity"])
    r = ArchiveReader(out)
    assert list(r.topics()) == ["/nav/controlled/velocity"]
    cols = r.read_topic("/nav/controlled/velocity")
    np.testing.assert_array_equal(cols["vector"][:, 0], np.arange(50))
    np.testing.assert_array_equal(cols["sequence"], np.arange(50))
    np.testing.assert_array_equal(cols["log_time_ns"], np.arange(50) * 100)


def test_message_sizes_change_between_calls_and_unsorted_input_is_sorted(tmp_path):
    out = tmp_path / "v.mcap"
    t = np.array([30, 10, 20], dtype=np.int64)
    with ArchiveWriter(out) as w:
        w.write_messages(
            "/nav/free/velocity",
            sch.VECTOR3_STAMPED,
            t,
            codec.encode_vector3_stamped(t, np.arange(9.0).reshape(3, 3)),
            sequence=np.array([3, 1, 2]),
        )
    cols = ArchiveReader(out).read_topic("/nav/free/velocity")
    np.testing.assert_array_equal(cols["log_time_ns"], [10, 20, 30])
    np.testing.assert_array_equal(cols["sequence"], [1, 2, 3])
    np.testing.assert_array_equal(cols["vector"][:, 0], [3.0, 6.0, 0.0])


def test_attachment_streamed_from_a_file_equals_the_in_memory_one(tmp_path):
    # add_attachment_file streams the file in small blocks (here 1000 bytes, so 10 blocks and
    # a partial one) and computes the CRC as they pass: the archive is byte for byte the one
    # add_attachment writes, and the mcap library reads the data back with its CRC checked.
    payload = np.random.default_rng(0).integers(0, 256, 10_500, dtype=np.uint8).tobytes()
    src = tmp_path / "dump.bin"
    src.write_bytes(payload)
    a, b = tmp_path / "mem.mcap", tmp_path / "file.mcap"
    with ArchiveWriter(a) as w:
        w.add_attachment("dump.bin", payload, "application/octet-stream", 7, 9)
    with ArchiveWriter(b) as w:
        w.add_attachment_file("dump.bin", src, "application/octet-stream", 7, 9,
                              block_bytes=1000)
    assert a.read_bytes() == b.read_bytes()
    with open(b, "rb") as fh:
        atts = list(make_reader(fh).iter_attachments())
    assert [(x.name, x.data, x.log_time, x.create_time) for x in atts] == [
        ("dump.bin", payload, 7, 9)]


def _write_parts(w: ArchiveWriter, part: int) -> None:
    """Part 0 or 1 of a small archive: a channel, a metadata record and an attachment each."""
    t = np.arange(1, 401, dtype=np.int64) * 10_000_000 + part * 10**10
    vec = np.random.default_rng(part).normal(size=(len(t), 3))
    w.write_messages(f"/nav/part{part}/velocity", sch.VECTOR3_STAMPED, t,
                     codec.encode_vector3_stamped(t, vec))
    w.add_metadata(f"part{part}", {"k": str(part)})
    w.add_attachment(f"part{part}.txt", f"attachment {part}".encode(), "text/plain")


def test_snapshot_is_a_complete_archive_and_leaves_the_final_file_unchanged(tmp_path):
    # pipeline process reads a snapshot of its output to make the certificate, then attaches
    # it: inside the with-block the file must be an MCAP every reader opens (summary, indexes,
    # CRCs) holding exactly what was written so far; after it, writing goes on and the final
    # file must be byte for byte the one written without a snapshot.
    plain, snapped = tmp_path / "plain.mcap", tmp_path / "snapped.mcap"
    with ArchiveWriter(plain) as w:
        _write_parts(w, 0)
        _write_parts(w, 1)
    with ArchiveWriter(snapped) as w:
        _write_parts(w, 0)
        with w.snapshot() as snap:
            assert snap != snapped and snap.parent == snapped.parent and not snapped.exists()
            reader = ArchiveReader(snap)
            assert list(reader.topics()) == ["/nav/part0/velocity"]
            assert reader.metadata() == {"part0": {"k": "0"}}
            with open(snap, "rb") as fh:
                lib = make_reader(fh, validate_crcs=True)
                assert [a.name for a in lib.iter_attachments()] == ["part0.txt"]
                assert lib.get_summary().statistics.message_count == 400
            assert len(_mcap_messages(snap, "/nav/part0/velocity")) == 400
            if RERUN.exists():
                check = subprocess.run([str(RERUN), "mcap", "check", str(snap)],
                                       capture_output=True, text=True)
                assert check.returncode == 0, check.stdout + check.stderr
        _write_parts(w, 1)
    assert snapped.read_bytes() == plain.read_bytes()
    assert len(_mcap_messages(snapped, "/nav/part1/velocity")) == 400


def test_zstd_and_lz4_archives_hold_the_same_messages(tmp_path):
    # lz4 is the chunk compression written (CHUNK_COMPRESSION); zstd archives (earlier versions)
    # read alike: the mcap library (CRCs checked) and our reader see the same messages.
    a = write_sample_archive(tmp_path / "lz4.mcap", compression="lz4")
    b = write_sample_archive(tmp_path / "zstd.mcap", compression="zstd")
    for path, kind in ((a.path, "lz4"), (b.path, "zstd")):
        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
        assert {ci.compression for ci in summary.chunk_indexes} == {kind}
    for topic in ("/imu/data", "/imu/temperature", "/imu/status", "/ingest/log"):
        ma, mb = _mcap_messages(a.path, topic), _mcap_messages(b.path, topic)
        assert [(m.message.log_time, m.message.sequence, m.message.data) for m in ma] == [
            (m.message.log_time, m.message.sequence, m.message.data) for m in mb]
        ra, rb = ArchiveReader(a.path).read_raw(topic), ArchiveReader(b.path).read_raw(topic)
        assert [bytes(x) for x in ra.data] == [bytes(x) for x in rb.data]
    with pytest.raises(ValueError, match="expected 'lz4' or 'zstd'"):
        ArchiveWriter(tmp_path / "x.mcap", compression="gzip")


@pytest.mark.parametrize("compression", ["lz4", "zstd"])
def test_worker_thread_writes_the_bytes_one_thread_writes(tmp_path, monkeypatch, compression):
    # The writer's worker thread compresses and writes chunks, streamed attachment blocks and
    # copied chunks while the caller goes on. With no job in flight (CHUNKS_IN_FLIGHT = 0 waits
    # for each at once) the writes happen in the caller's order one by one: the files, the
    # copies made of them and their snapshot must be equal byte for byte.
    from pipeline.archive import writer as writer_mod

    dump = tmp_path / "unit.bin"
    dump.write_bytes(np.random.default_rng(3).integers(0, 256, 10_500, np.uint8).tobytes())

    def write_all(tag: str) -> tuple[bytes, bytes, bytes]:
        raw = write_sample_archive(tmp_path / f"{tag}.mcap", compression=compression, dump=dump)
        out = tmp_path / f"{tag}.processed.mcap"
        with ArchiveWriter(out, compression=compression) as w:
            w.copy_from(raw.path)
            _write_parts(w, 0)
            with w.snapshot() as snap:
                snap_bytes = snap.read_bytes()
            _write_parts(w, 1)
        return raw.path.read_bytes(), out.read_bytes(), snap_bytes

    threaded = write_all("threaded")
    monkeypatch.setattr(writer_mod, "CHUNKS_IN_FLIGHT", 0)
    one_by_one = write_all("one-by-one")
    assert threaded == one_by_one
    assert len(_mcap_messages(tmp_path / "threaded.processed.mcap", "/imu/data")) == N_IMU


@pytest.mark.parametrize("blocks", [[1], [7, 1, 993, 2000], [5000]])
def test_channel_stream_writes_the_bytes_of_one_call(tmp_path, blocks):
    # ChannelStream (ingest's /imu/data, process's /nav) writes whole chunks as blocks come
    # and holds the rest: any split, including blocks shorter and longer than a chunk (64 KiB:
    # 186 IMU messages), gives the file of one write_messages call, sequence numbers included.
    from pipeline.archive.writer import ChannelStream

    n = 5000
    t = np.arange(1, n + 1, dtype=np.int64) * 2_500_000
    rng = np.random.default_rng(5)
    data = codec.encode_imu(t, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))
    seq = np.arange(n, dtype=np.int64) + 2**32 - 10  # crosses the u32 wrap
    whole, streamed = tmp_path / "whole.mcap", tmp_path / "streamed.mcap"
    with ArchiveWriter(whole, chunk_size=64 << 10) as w:
        w.write_messages("/imu/data", sch.IMU, t, data, sequence=seq)
    with ArchiveWriter(streamed, chunk_size=64 << 10) as w:
        stream = ChannelStream(w, "/imu/data", sch.IMU)
        at = 0
        for size in blocks * (n // sum(blocks) + 1):
            b = min(n, at + size)
            stream.add(t[at:b], data[at:b], seq[at:b])
            at = b
        stream.close()
    assert at == n
    assert streamed.read_bytes() == whole.read_bytes()
