"""The viewer reads every long channel chunk by chunk and reduces it as it reads.

Real MCAP archives (the archive layer's writer and codec), read back independently with
:meth:`ArchiveReader.read_topic`, and real Rerun recordings read back with Rerun's own reader.
A record of 7003 navigation samples at 10 Hz with a budget of 1000 points per series gives
blocks of 8 (ceil(7003 / 1000)), so the block means go through both of their paths (k >= 2
summed in order, the 1-column temperature by numpy) and the last 3 samples are an
incomplete block, dropped. The archive is written twice, once with every channel in one chunk
and once in chunks of a few dozen messages whose boundaries cut blocks in two; a one-sample
spike of the velocity error sits on the first message of a chunk, in the middle of a block.
"""

from __future__ import annotations

import math
import subprocess
import tracemalloc

import numpy as np
import pytest
from test_view import RERUN, _rrd_entities, _scalars

from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive import wire as rec
from pipeline.archive.reader import ArchiveReader
from pipeline.archive.writer import ArchiveWriter
from pipeline.view.decimate import picked_rows
from pipeline.view.load import load_view_data
from pipeline.view.recording import write_rrd

N = 7003  # 10 Hz navigation samples
MAX_POINTS = 1000
BLOCK = 8  # ceil(N / MAX_POINTS)
SMALL_CHUNK = 4096  # bytes: a few dozen messages per chunk
RATE_HZ = 100.0
T0_NS = 7 * 10**9
ARCSEC_PER_RAD = 180.0 * 3600.0 / math.pi
DPH_PER_RADPS = ARCSEC_PER_RAD  # (deg/h) per (rad/s): the same factor


def _per_chunk(chunk_size: int) -> int:
    """Messages of a Vector3Stamped per chunk of the writer at ``chunk_size``."""
    size = codec.encode_vector3_stamped(np.zeros(1, np.int64), np.zeros((1, 3))).shape[1]
    return max(1, chunk_size // (rec.MESSAGE_PREFIX + size))


def _spike_index() -> int:
    """The first message of a chunk that is neither the first nor the last of its block."""
    m = _per_chunk(SMALL_CHUNK)
    k = next(k for k in range(20, 200) if (k * m) % BLOCK not in (0, BLOCK - 1))
    return k * m


def _channels() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(11)
    t_nav = T0_NS + np.arange(1, N + 1, dtype=np.int64) * 100_000_000
    vel = rng.normal(0.0, 1e-4, (N, 3))
    vel[_spike_index(), 0] = 2.0  # one sample of 2 m/s
    phi = rng.normal(0.0, 1e-5, (N, 3)) + np.array([0.0, 0.0, 3e-4])
    quat = rng.normal(0.0, 1.0, (N, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return {"t_nav": t_nav, "vel": vel, "phi": phi, "quat": quat,
            "rate": rng.normal(0.0, 1e-7, (N, 3)), "temp": 30.0 + rng.normal(0.0, 0.1, N),
            "bias": rng.normal(0.1, 0.01, (N, 3)), "sigma": np.abs(rng.normal(0.0, 0.01, (N, 3)))}


def _write(path, ch: dict[str, np.ndarray], chunk_size: int, split: bool = False) -> None:
    """The channels of a processed archive; ``split``: the velocity written in two calls
    (odd samples, then even ones), so its chunks overlap in time."""
    t = ch["t_nav"]
    n_imu = N * 10
    t_imu = T0_NS + np.arange(1, n_imu + 1, dtype=np.int64) * 10_000_000
    with ArchiveWriter(path, chunk_size=chunk_size) as w:
        w.write_messages("/imu/data", sch.IMU, t_imu, codec.encode_imu(
            t_imu, np.zeros((n_imu, 3)), np.tile([0.0, 0.0, 9.81], (n_imu, 1))))
        w.write_messages("/imu/temperature", sch.TEMPERATURE, t,
                         codec.encode_temperature(t, ch["temp"]))
        if split:
            for part in (slice(1, None, 2), slice(0, None, 2)):
                w.write_messages("/nav/free/velocity", sch.VECTOR3_STAMPED, t[part],
                                 codec.encode_vector3_stamped(t[part], ch["vel"][part]))
        else:
            w.write_messages("/nav/free/velocity", sch.VECTOR3_STAMPED, t,
                             codec.encode_vector3_stamped(t, ch["vel"]))
        w.write_messages("/nav/free/attitude_error", sch.VECTOR3_STAMPED, t,
                         codec.encode_vector3_stamped(t, ch["phi"]))
        w.write_messages("/nav/free/attitude", sch.QUATERNION_STAMPED, t,
                         codec.encode_quaternion_stamped(t, ch["quat"]))
        w.write_messages("/nav/controlled/control_rate", sch.VECTOR3_STAMPED, t,
                         codec.encode_vector3_stamped(t, ch["rate"]))
        w.write_messages("/estimate/traditional/gyro_bias", sch.GYRO_BIAS_ESTIMATE, t,
                         codec.encode_gyro_bias_estimate(t, ch["bias"], ch["sigma"],
                                                         method="traditional",
                                                         window_start_s=0.0, window_end_s=1.0))
        w.add_metadata("session", {"rate_hz": repr(RATE_HZ), "source_sha256": "ab" * 32})


@pytest.fixture(scope="module")
def archives(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("stream")
    ch = _channels()
    paths = {"whole": tmp / "whole.mcap", "chunked": tmp / "chunked.mcap",
             "overlapping": tmp / "overlapping.mcap"}
    _write(paths["whole"], ch, chunk_size=1 << 30)
    _write(paths["chunked"], ch, chunk_size=SMALL_CHUNK)
    _write(paths["overlapping"], ch, chunk_size=SMALL_CHUNK, split=True)
    return ch, paths


def _view(path, out):
    data = load_view_data(path, raw_rate_hz=10.0, max_points=MAX_POINTS)
    write_rrd(data, out, magnify=1000.0)
    return data, _rrd_entities(out)


@pytest.fixture(scope="module")
def viewed(archives, tmp_path_factory):
    _ch, paths = archives
    tmp = tmp_path_factory.mktemp("stream-rrd")
    return {name: _view(path, tmp / f"{name}.rrd") for name, path in paths.items()}


def test_the_chunks_cut_blocks_and_the_spike_opens_a_chunk(archives) -> None:
    ch, paths = archives
    reader = ArchiveReader(paths["chunked"])
    cid = next(c for c, info in reader.summary.channels.items()
               if info.topic == "/nav/free/velocity")
    starts = sorted(ci.message_start_time for ci in reader.summary.chunk_indexes
                    if cid in ci.message_index_offsets)
    assert len(starts) > 50
    spike = _spike_index()
    assert int(ch["t_nav"][spike]) in starts and spike % BLOCK not in (0, BLOCK - 1)
    assert len(ArchiveReader(paths["whole"]).summary.chunk_indexes) == 7  # one per channel


def _record_ns(t_log: np.ndarray) -> np.ndarray:
    return t_log - T0_NS  # first IMU sample at T0 + one period: record time = log - T0


def test_reduced_series_equal_the_whole_channels_reduced(archives, viewed) -> None:
    """What the recording holds equals the block means (numpy's mean over each block of 8),
    min and max of the whole channels read back independently, bit for bit."""
    ch, paths = archives
    reader = ArchiveReader(paths["whole"])
    _data, ent = viewed["chunked"]
    k = N // BLOCK
    stamps = _record_ns(reader.read_topic("/nav/free/velocity")["log_time_ns"])[BLOCK - 1::BLOCK]
    for entity, topic, field, shown in (
        ("/nav/free/velocity_error_mps", "/nav/free/velocity", "vector", lambda v: v[:, :2]),
        ("/nav/free/attitude_error_arcsec", "/nav/free/attitude_error", "vector",
         lambda v: v * ARCSEC_PER_RAD),
        ("/nav/controlled/control_rate_dph", "/nav/controlled/control_rate", "vector",
         lambda v: v * DPH_PER_RADPS),
        ("/imu/temperature_c", "/imu/temperature", "temperature", lambda v: v.reshape(-1, 1)),
    ):
        values = shown(np.asarray(reader.read_topic(topic)[field], dtype=np.float64))
        blocks = values[: k * BLOCK].reshape(k, BLOCK, -1)
        np.testing.assert_array_equal(ent[entity]["time_ns"], stamps)
        np.testing.assert_array_equal(_scalars(ent[entity]), blocks.mean(axis=1))
        lohi = _scalars(ent[f"{entity}/envelope"]).reshape(k, -1, 2)
        np.testing.assert_array_equal(lohi[:, :, 0], blocks.min(axis=1))
        np.testing.assert_array_equal(lohi[:, :, 1], blocks.max(axis=1))
    # The spike: its block's mean is diluted 8 times, its envelope's max is the spike itself.
    b = _spike_index() // BLOCK
    env = _scalars(ent["/nav/free/velocity_error_mps/envelope"])
    assert env[b, 1] == 2.0
    assert np.delete(env[:, 1], b).max() < 1e-3  # 1e-4 m/s noise: 10 sigma
    assert _scalars(ent["/nav/free/velocity_error_mps"])[b, 0] == pytest.approx(0.25, abs=1e-3)
    # The running estimate and the 3D view: every 8th sample itself.
    rows = picked_rows(N, BLOCK)
    est = _scalars(ent["/estimate/X/traditional"])
    np.testing.assert_array_equal(est[:, 0], ch["bias"][rows, 0])
    np.testing.assert_array_equal(est[:, 1], ch["bias"][rows, 0] + ch["sigma"][rows, 0])
    assert len(ent["/unit/free/body"]["time_ns"]) == k


def test_chunked_and_overlapping_archives_log_the_same_recording(viewed) -> None:
    """Chunk boundaries (and chunks overlapping in time, read whole and sorted) change
    nothing: every entity of the recording equals the one-chunk archive's, bit for bit."""
    _d, whole = viewed["whole"]
    for name in ("chunked", "overlapping"):
        data, ent = viewed[name]
        assert set(ent) == set(whole)
        for entity, cols in whole.items():
            if entity.startswith("/__properties"):  # the recording's start time
                continue
            for key, value in cols.items():
                if key.startswith("static:"):
                    assert ent[entity][key] == value, (name, entity, key)
                else:
                    np.testing.assert_array_equal(np.asarray(ent[entity][key], dtype=object),
                                                  np.asarray(value, dtype=object),
                                                  err_msg=f"{name} {entity} {key}")
        assert data.largest_attitude_error_rad == viewed["whole"][0].largest_attitude_error_rad


def test_largest_attitude_error_is_over_every_sample(archives, viewed) -> None:
    ch, _paths = archives
    data, _ent = viewed["chunked"]
    assert data.largest_attitude_error_rad == float(np.max(np.linalg.norm(ch["phi"], axis=1)))


def test_recordings_verify(tmp_path, archives) -> None:
    _ch, paths = archives
    out = tmp_path / "verify.rrd"
    write_rrd(load_view_data(paths["chunked"], raw_rate_hz=10.0, max_points=MAX_POINTS), out,
              magnify=1000.0)
    proc = subprocess.run([str(RERUN), "rrd", "verify", str(out)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_memory_does_not_grow_with_the_channel(tmp_path) -> None:
    """A 10 Hz channel of 300,000 messages (8.3 h) in 64 KiB chunks (about 370): reading it
    whole (as the viewer did) allocates its payloads and columns at once, about 49 MB above
    the reader's summary; reduced as it is read to at most 1000 points, the peak is one chunk
    plus the shown points above it, 0.4 MB measured, bounded here at 1.5 MB (python
    allocations traced by tracemalloc, numpy's included)."""
    n = 300_000
    t = T0_NS + np.arange(1, n + 1, dtype=np.int64) * 100_000_000
    path = tmp_path / "long.mcap"
    with ArchiveWriter(path, chunk_size=64 << 10) as w:
        t_imu = T0_NS + np.arange(1, 11, dtype=np.int64) * 10_000_000
        w.write_messages("/imu/data", sch.IMU, t_imu, codec.encode_imu(
            t_imu, np.zeros((10, 3)), np.zeros((10, 3))))
        w.write_messages("/nav/free/velocity", sch.VECTOR3_STAMPED, t,
                         codec.encode_vector3_stamped(t, np.ones((n, 3))))
        w.add_metadata("session", {"rate_hz": repr(RATE_HZ), "source_sha256": "cd" * 32})

    def peak_bytes(fn) -> int:
        tracemalloc.start()
        try:
            fn()
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    summary = peak_bytes(lambda: ArchiveReader(path).metadata())  # its chunk index
    whole = peak_bytes(lambda: ArchiveReader(path).read_topic("/nav/free/velocity"))
    data = None

    def load() -> None:
        nonlocal data
        data = load_view_data(path, raw_rate_hz=10.0, max_points=MAX_POINTS)

    streamed = peak_bytes(load)
    assert data is not None and len(data.velocity_error_mps["free"]) == MAX_POINTS
    assert len(ArchiveReader(path).summary.chunk_indexes) > 300
    assert whole - summary > 20e6  # the bound below would catch a whole read
    assert streamed - summary < 1.5e6, (summary, streamed, whole)


def test_raw_series_keep_to_their_point_budget_with_the_spike(tmp_path) -> None:
    """/imu/data of 100,003 samples at 100 Hz would be 10,000 points at 10 Hz; with a budget of
    700 points the blocks grow to ceil(100,003 / 700) = 143 samples (the last 48 samples an
    incomplete block, dropped), 699 points, and a one-sample gyro spike in the middle of a block
    is still the maximum of its block's envelope (the mean shows it diluted 143 times)."""
    n = 100_003
    t_imu = T0_NS + np.arange(1, n + 1, dtype=np.int64) * 10_000_000
    gyro = np.random.default_rng(5).normal(0.0, 1e-6, (n, 3))
    spike = 143 * 300 + 70
    gyro[spike, 1] = 0.5  # rad/s
    path = tmp_path / "raw.mcap"
    with ArchiveWriter(path, chunk_size=64 << 10) as w:
        w.write_messages("/imu/data", sch.IMU, t_imu, codec.encode_imu(
            t_imu, gyro, np.tile([0.0, 0.0, 9.81], (n, 1))))
        w.add_metadata("session", {"rate_hz": repr(RATE_HZ), "source_sha256": "ef" * 32})
    env = load_view_data(path, raw_rate_hz=10.0, raw_points_max=700).imu_envelope
    assert env.block == 143 and len(env.time_ns) == n // 143 == 699
    assert env.gyro_max[300, 1] == 0.5
    assert env.gyro_mean[300, 1] == pytest.approx(0.5 / 143, abs=1e-6)
    assert np.all(np.delete(env.gyro_max[:, 1], 300) < 1e-4)
    # within the budget the rate asked for holds: 10 samples a point
    assert load_view_data(path, raw_rate_hz=10.0).imu_envelope.block == 10
