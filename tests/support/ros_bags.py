"""ROS bags for the tests, written with ``rosbags``: a record (RFU increments) as an IMU topic
in REP 103's FLU, in each of the forms ingest reads (ROS 2 MCAP, rosbag2 sqlite3 folder, ROS 1).
"""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from pipeline.core.model import ImuRecord
from pipeline.ingest.timestamps import NS_PER_S

FORMS = ("ros2-mcap", "ros2-sqlite3", "ros1")
TS2 = get_typestore(Stores.ROS2_HUMBLE)
TS1 = get_typestore(Stores.ROS1_NOETIC)
#: The project's RFU -> REP 103's FLU (x forward = Y, y left = -X, z up = Z).
RFU_TO_FLU = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def imu_message(ros1: bool, stamp_ns: int, w: np.ndarray, f: np.ndarray, seq: int) -> object:
    ts = TS1 if ros1 else TS2
    t = stamp(ts, stamp_ns)
    header_type = ts.types["std_msgs/msg/Header"]
    header = (header_type(seq=seq, stamp=t, frame_id="imu_link") if ros1
              else header_type(stamp=t, frame_id="imu_link"))
    v = ts.types["geometry_msgs/msg/Vector3"]
    return ts.types["sensor_msgs/msg/Imu"](
        header=header,
        orientation=ts.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.full(9, -1.0),
        angular_velocity=v(x=float(w[0]), y=float(w[1]), z=float(w[2])),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=v(x=float(f[0]), y=float(f[1]), z=float(f[2])),
        linear_acceleration_covariance=np.zeros(9),
    )


def write_bag(path: Path, form: str, record: ImuRecord, *, stamps_ns: np.ndarray | None = None,
              topic: str = "/imu/data_raw", extra_imu_topic: str | None = None,
              temperature_topic: str | None = None) -> Path:
    """Write ``record`` (RFU increments) as a bag of ``form`` in FLU with rosbags; the stored
    (log) order is that of ``stamps_ns`` as given (default: the record's own times)."""
    ros1 = form == "ros1"
    ts = TS1 if ros1 else TS2
    serialize = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    if stamps_ns is None:
        stamps_ns = np.rint(record.time_s * NS_PER_S).astype(np.int64)
    w_flu = record.gyro_rate_radps @ RFU_TO_FLU.T
    f_flu = record.specific_force_mps2 @ RFU_TO_FLU.T
    imu_type, temp_type = "sensor_msgs/msg/Imu", "sensor_msgs/msg/Temperature"
    with open_writer(path, form) as writer:
        conn = writer.add_connection(topic, imu_type, typestore=ts)
        extra = (writer.add_connection(extra_imu_topic, imu_type, typestore=ts)
                 if extra_imu_topic else None)
        temp = (writer.add_connection(temperature_topic, temp_type, typestore=ts)
                if temperature_topic else None)
        log_ns = np.sort(stamps_ns) + 10**6  # logged 1 ms after, in stored order
        for k in range(len(record)):
            s = int(stamps_ns[k])
            raw = serialize(imu_message(ros1, s, w_flu[k], f_flu[k], k), imu_type)
            writer.write(conn, int(log_ns[k]), raw)
            if extra is not None:
                writer.write(extra, int(log_ns[k]), raw)
            if temp is not None and k % 100 == 0:
                header = (ts.types["std_msgs/msg/Header"](seq=k, stamp=stamp(ts, s), frame_id="")
                          if ros1 else ts.types["std_msgs/msg/Header"](stamp=stamp(ts, s),
                                                                       frame_id=""))
                msg = ts.types[temp_type](header=header,
                                          temperature=float(record.temperature_c[k]),
                                          variance=0.0)
                writer.write(temp, int(log_ns[k]), serialize(msg, temp_type))
    if form == "ros2-mcap":  # a bare .mcap, as a recorder leaves it, without the folder
        mcap = next(path.glob("*.mcap"))
        bare = path.with_suffix(".mcap")
        shutil.move(mcap, bare)
        shutil.rmtree(path)
        return bare
    return path


def open_writer(path: Path, form: str) -> Writer1 | Writer2:
    """A rosbags writer of ``form`` at ``path`` (ROS 1 bag, or a rosbag2 folder in MCAP or
    sqlite3 storage), to be used as a context manager."""
    if form == "ros1":
        return Writer1(path)
    plugin = StoragePlugin.MCAP if form == "ros2-mcap" else StoragePlugin.SQLITE3
    return Writer2(path, version=9, storage_plugin=plugin)


def write_same_messages(path: Path, form: str, stamps_ns: np.ndarray, *, topic: str = "/imu",
                        w: tuple[float, ...] = (1.0, 1.0, 1.0),
                        f: tuple[float, ...] = (1.0, 1.0, 1.0),
                        log_ns: np.ndarray | None = None) -> Path:
    """A bag of one Imu message (rates ``w``, specific force ``f``, FLU) repeated with the
    stamps ``stamps_ns`` patched in (sec and nanosec at bytes 4..12 in both serializations):
    quick to write, for memory tests and benchmarks. ``log_ns``: the log times (default
    1 s plus the message's index in ns)."""
    ros1 = form == "ros1"
    ts = TS1 if ros1 else TS2
    serialize = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    template = bytearray(serialize(imu_message(ros1, 0, np.asarray(w), np.asarray(f), 0),
                                   "sensor_msgs/msg/Imu"))
    if log_ns is None:
        log_ns = 10**9 + np.arange(len(stamps_ns))
    with open_writer(path, form) as writer:
        conn = writer.add_connection(topic, "sensor_msgs/msg/Imu", typestore=ts)
        for s, t_log in zip(stamps_ns.tolist(), log_ns.tolist(), strict=True):
            struct.pack_into("<II", template, 4, s // NS_PER_S, s % NS_PER_S)
            writer.write(conn, t_log, bytes(template))
    return path


def stamp(ts, stamp_ns: int) -> object:
    return ts.types["builtin_interfaces/msg/Time"](sec=stamp_ns // NS_PER_S,
                                                   nanosec=stamp_ns % NS_PER_S)


def bag_path(tmp: Path, form: str) -> Path:
    """Where :func:`write_bag` writes a bag of ``form`` in ``tmp`` (ros2-mcap: a folder
    replaced by the bare ``.mcap`` beside it)."""
    return tmp / ("unit.bag" if form == "ros1" else f"unit-{form}")
