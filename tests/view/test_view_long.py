"""The viewer on a record longer than the per-series budget (pipeline/view/decimate.py).

An archive of 5200 s with /imu/data and the navigation series at 10 Hz (52,000 samples each,
more than the 50,000 points a series may hold, so blocks of 2) and estimates at 1 Hz (5200,
passed whole). The free-mode velocity error holds one sample of 1 m/s at sample 20,001: its
block mean is 0.5 m/s, its envelope's max the spike itself. Read back with Rerun's own reader
and checked by ``rerun rrd verify``.
"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from test_view import RERUN, _rrd_entities, _scalars

from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive.reader import ArchiveReader
from pipeline.archive.writer import ArchiveWriter
from pipeline.view import view
from pipeline.view.decimate import SHOWN_POINTS_MAX

N = 52_000  # 5200 s at 10 Hz
SPIKE = 30_001


@pytest.fixture(scope="module")
def long_view(tmp_path_factory):
    path = tmp_path_factory.mktemp("long") / "long.mcap"
    t = 5 * 10**9 + np.arange(1, N + 1, dtype=np.int64) * 100_000_000  # 10 Hz log times
    rng = np.random.default_rng(3)
    vel = np.stack([np.sin(np.arange(N) / 5000.0), np.cos(np.arange(N) / 5000.0),
                    np.zeros(N)], axis=1) * 1e-3 + rng.normal(0, 1e-6, (N, 3))
    vel[SPIKE, 0] = 1.0
    phi = rng.normal(0, 1e-6, (N, 3))
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (N, 1))
    est_t = t[9::10]
    with ArchiveWriter(path) as w:
        w.write_messages("/imu/data", sch.IMU, t, codec.encode_imu(
            t, rng.normal(0, 1e-5, (N, 3)), np.tile([0.0, 0.0, 9.81], (N, 1))))
        w.write_messages("/nav/free/velocity", sch.VECTOR3_STAMPED, t,
                         codec.encode_vector3_stamped(t, vel))
        w.write_messages("/nav/free/attitude_error", sch.VECTOR3_STAMPED, t,
                         codec.encode_vector3_stamped(t, phi))
        w.write_messages("/nav/free/attitude", sch.QUATERNION_STAMPED, t,
                         codec.encode_quaternion_stamped(t, quat))
        w.write_messages("/estimate/direct/gyro_bias", sch.GYRO_BIAS_ESTIMATE, est_t,
                         codec.encode_gyro_bias_estimate(
                             est_t, np.full((est_t.size, 3), 0.1), np.full((est_t.size, 3), 0.01),
                             method="direct", window_start_s=0.0,
                             window_end_s=np.arange(1.0, est_t.size + 1.0)))
        w.add_metadata("session", {"rate_hz": "10.0"})
    out = view(path, save=path.with_suffix(".rrd"), magnify=1000.0, announce=lambda _l: None)
    return out, _rrd_entities(out), t, vel


def test_long_navigation_series_are_block_means_with_envelopes(long_view) -> None:
    out, ent, t, vel = long_view
    assert N > SHOWN_POINTS_MAX and N // 2 <= SHOWN_POINTS_MAX  # blocks of 2
    shown = ent["/nav/free/velocity_error_mps"]
    env = ent["/nav/free/velocity_error_mps/envelope"]
    k = N // 2
    # stamped at each block's last sample, in record time (first sample at one period)
    expect_t = t[1::2] - t[0] + 100_000_000
    np.testing.assert_array_equal(shown["time_ns"], expect_t)
    np.testing.assert_array_equal(env["time_ns"], expect_t)
    pairs = vel[:, :2].reshape(k, 2, 2)
    np.testing.assert_array_equal(_scalars(shown), pairs.mean(axis=1))  # float64 passed through
    lohi = _scalars(env).reshape(k, 2, 2)  # (block, axis, min/max)
    np.testing.assert_array_equal(lohi[:, :, 0], pairs.min(axis=1))
    np.testing.assert_array_equal(lohi[:, :, 1], pairs.max(axis=1))
    b = SPIKE // 2
    assert _scalars(shown)[b, 0] == pytest.approx(0.5, abs=1e-3)
    assert lohi[b, 0, 1] == 1.0  # the spike itself, exactly
    assert env["static:SeriesLines:names"][:2] == ["V_E free min [m/s]", "V_E free max [m/s]"]
    assert len(ent["/nav/free/attitude_error_arcsec"]["time_ns"]) == k
    # the 3D view: every second attitude, at the same stamps
    np.testing.assert_array_equal(ent["/unit/free/body"]["time_ns"], expect_t)


def test_short_estimates_pass_whole_and_the_recording_verifies(long_view) -> None:
    out, ent, _t, _vel = long_view
    assert len(ent["/estimate/X/direct"]["time_ns"]) == N // 10
    proc = subprocess.run([str(RERUN), "rrd", "verify", str(out)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_a_series_longer_than_one_send_arrives_whole(long_view) -> None:
    """The raw rates at the record's own 10 Hz are 52,000 rows, sent to Rerun in slices of
    SEND_ROWS (each flushed to the file): every row is there once, in order, exact."""
    from pipeline.view.timeseries import SEND_ROWS

    out, ent, t, _vel = long_view
    gyro = ent["/imu/gyro_rate_dph"]
    assert N > SEND_ROWS
    np.testing.assert_array_equal(gyro["time_ns"], t - t[0] + 100_000_000)
    w = ArchiveReader(out.with_suffix(".mcap")).read_topic("/imu/data")["angular_velocity"]
    np.testing.assert_array_equal(_scalars(gyro), w * (180.0 * 3600.0 / np.pi))
