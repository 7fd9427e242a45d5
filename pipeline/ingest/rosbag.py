"""ROS bags as ingest sources: ROS 2 (a bare ``.mcap``, a rosbag2 folder with ``.db3`` or
``.mcap``) and ROS 1 ``.bag``, read with the ``rosbags`` library.

The IMU topic carries ``sensor_msgs/msg/Imu``: its angular velocity [rad/s] and linear
acceleration (specific force) [m/s^2] become increments over the estimated sample period,
``dtheta = omega * dt`` and ``dv = f * dt``, in the project's RFU after the source's axis map
(:mod:`pipeline.ingest.frames`; REP 103's FLU by default). A ``sensor_msgs/msg/Temperature``
topic, when named, gives each sample the latest temperature at or before it.

Bounded memory, two passes (:class:`RosbagSamples`): pass 1 reads only the stamps (header
stamps straight from the serialized bytes, or the bag's log times) and examines them
(:mod:`pipeline.ingest.timestamps`); pass 2 reads the samples again and yields them in blocks,
in time order by a permutation of indices, holding only the messages read ahead of their place.
"""

from __future__ import annotations

import struct
from array import array
from collections.abc import Iterator
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.core.errors import DumpFormatError, PipelineError
from pipeline.core.model import Diagnostics, ImuRecord
from pipeline.core.session import Session
from pipeline.core.vocabulary import STATUS_ALL_VALID, DumpForm
from pipeline.ingest.arrays import ACCEL_UNITS, GYRO_UNITS, latest_at, source_sha256
from pipeline.ingest.frames import ROS_DEFAULT_FRAME, AxisMap, parse_frame
from pipeline.ingest.timestamps import NS_PER_S, TimedSamples, TimeFindings, examine_stamps

if TYPE_CHECKING:
    from rosbags.rosbag1 import Reader as Rosbag1Reader

IMU_TYPE = "sensor_msgs/msg/Imu"
TEMPERATURE_TYPE = "sensor_msgs/msg/Temperature"
#: ``--time``: the IMU message's header stamp, or the time the bag logged it.
TIME_SOURCES = ("header", "log")
#: Samples per block of pass 2.
BLOCK_SAMPLES = 1 << 16
#: Doubles of sensor_msgs/msg/Imu before angular_velocity and before linear_acceleration,
#: counted from the orientation (quaternion 4, covariance 9, vector 3, covariance 9).
_ANGULAR_AT, _LINEAR_AT, _DOUBLES = 13, 25, 37
#: sensor_msgs/msg/Imu's units: angular velocity [rad/s], linear acceleration [m/s^2].
_RATE_GYRO, _RATE_ACCEL = GYRO_UNITS["rad/s"], ACCEL_UNITS["m/s^2"]


@dataclass(frozen=True)
class SourceOptions:
    """How to read a source that is not a unit dump (the options of ``pipeline ingest``).

    Attributes:
        topic: the IMU topic (``--topic``); None: the only ``sensor_msgs/msg/Imu`` topic.
        temperature_topic: a ``sensor_msgs/msg/Temperature`` topic (``--temperature-topic``).
        time: ``header`` (the messages' header stamps) or ``log`` (``--time``).
        frame: the source's body axes (``--frame``: rfu, flu, frd or AXES); None: flu.
        attach: attach the original file(s) to the archive (``--no-attach``: only the sha256).
        form: the input's form (``--format``); None: detected from the content.
        format_spec: a format file describing a unit's own dump (``--format-spec``,
            :mod:`pipeline.ingest.formatspec`); None: the input is one of the known forms.
    """

    topic: str | None = None
    temperature_topic: str | None = None
    time: str = "header"
    frame: str | None = None
    attach: bool = True
    form: DumpForm | None = None
    format_spec: Path | None = None


def _stamp_ns(raw: bytes | memoryview, is2: bool) -> int:
    """The header stamp of a serialized message that starts with std_msgs/msg/Header: CDR
    (ROS 2) puts sec, nanosec after the 4-byte encapsulation, ROS 1 after the seq."""
    if is2:
        sec, nsec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
    else:
        sec, nsec = struct.unpack_from("<II", raw, 4)
    return sec * NS_PER_S + nsec


def _after_header(raw: bytes | memoryview, is2: bool) -> tuple[int, str]:
    """Byte offset of the first field after std_msgs/msg/Header, and the struct byte order.

    CDR aligns a double to 8 bytes counted from the end of its 4-byte encapsulation; ROS 1
    packs the fields without padding.
    """
    if is2:
        fmt = "<" if raw[1] == 1 else ">"
        (length,) = struct.unpack_from(fmt + "I", raw, 12)
        end = 16 + length
        return 4 + -(-(end - 4) // 8) * 8, fmt
    (length,) = struct.unpack_from("<I", raw, 12)
    return 16 + length, "<"


def _imu_values(raw: bytes | memoryview, is2: bool) -> tuple[float, ...]:
    """angular_velocity x, y, z and linear_acceleration x, y, z of a serialized Imu.

    Raises:
        ValueError: a message too short for its fields.
    """
    start, fmt = _after_header(raw, is2)
    if len(raw) < start + 8 * _DOUBLES:
        raise ValueError(f"{len(raw)} bytes, expected at least {start + 8 * _DOUBLES}")
    w = struct.unpack_from(fmt + "3d", raw, start + 8 * _ANGULAR_AT)
    f = struct.unpack_from(fmt + "3d", raw, start + 8 * _LINEAR_AT)
    return (*w, *f)


def _temperature_value(raw: bytes | memoryview, is2: bool) -> float:
    """The temperature [deg C] of a serialized sensor_msgs/msg/Temperature."""
    start, fmt = _after_header(raw, is2)
    return float(struct.unpack_from(fmt + "d", raw, start)[0])


class _Bag:
    """The connections and the raw messages of a bag, in stored order.

    ROS 2 (folder or bare ``.mcap``) through rosbags' ``rosbag2.Reader``; ROS 1 through its
    ``rosbag1.Reader`` without the per-message index it keeps (about 140 bytes a message,
    1.6 GB for 8 h at 400 Hz): the chunks are read one at a time in file order instead.
    """

    def __init__(self, path: Path, form: DumpForm) -> None:
        self.name = f"{path.name}: {form}"
        self.is2 = form != DumpForm.ROS1_BAG
        if self.is2:  # (not AnyReader: it takes any folder named *.bag for ROS 1)
            from rosbags.rosbag2 import Reader

            self._ros2 = Reader(path)
            self._ros2.open()
            self.connections = list(self._ros2.connections)
        else:
            self._ros1 = _lean_ros1_reader(path)
            self.connections = list(self._ros1.connections)

    def messages(self, connections: list) -> Iterator[tuple[int, bytes]]:
        """(log time ns, serialized message) of ``connections`` (at least one).

        Raises:
            DumpFormatError: a damaged bag (a truncated chunk, a bad record).
        """
        try:
            if self.is2:
                for _conn, log_ns, raw in self._ros2.messages(connections=connections):
                    yield log_ns, raw
            else:
                yield from self._ros1_messages(connections)
        except Exception as exc:  # rosbags raises its own errors, struct's and the codecs'
            raise DumpFormatError(f"{self.name}: damaged ({type(exc).__name__}: {exc})"
                                  ) from None

    def _ros1_messages(self, connections: list) -> Iterator[tuple[int, bytes]]:
        from rosbags.rosbag1.reader import Header, RecordType

        reader = self._ros1
        bio = reader.bio
        assert bio is not None
        ids = {c.id for c in connections}
        for info in reader.chunk_infos:
            if not ids & info.connection_counts.keys():
                continue
            chunk = reader.chunks[info.pos]
            bio.seek(chunk.datapos)
            data = BytesIO(chunk.decompressor(bio.read(chunk.datasize)))
            end = data.getbuffer().nbytes
            while data.tell() < end:
                header = Header.read(data)
                (size,) = struct.unpack("<I", data.read(4))
                if (header.get_uint8("op") == RecordType.MSGDATA
                        and header.get_uint32("conn") in ids):
                    yield header.get_time("time"), data.read(size)
                else:
                    data.seek(size, 1)

    def close(self) -> None:
        if self.is2:
            if self._ros2.is_open:
                self._ros2.close()
        elif self._ros1.bio is not None:
            self._ros1.close()


def _lean_ros1_reader(path: Path) -> Rosbag1Reader:
    """rosbags' ROS 1 reader, opened, that skips the index data records instead of keeping
    one entry per message (connections and chunk records are read as usual)."""
    from rosbags.rosbag1 import Reader

    class LeanReader(Reader):
        def read_index_data(self, pos: int, indexes: dict) -> None:
            assert self.bio
            buf = self.bio.read(55)  # header length, the 47-byte header, data length
            self.bio.seek(struct.unpack_from("<I", buf, 51)[0], 1)

    reader = LeanReader(path)
    reader.open()
    return reader


class RosbagSamples(TimedSamples):
    """A ROS bag's IMU topic as a :class:`pipeline.ingest.dump.DumpSamples` (two passes)."""

    def __init__(self, path: Path, form: DumpForm, options: SourceOptions | None = None, *,
                 block_samples: int = BLOCK_SAMPLES) -> None:
        self.path = Path(path)
        self.form = form
        self.options = opts = options or SourceOptions()
        self.header = Session()
        self._block = block_samples
        if opts.time not in TIME_SOURCES:
            raise PipelineError(f"--time {opts.time!r}: expected header or log")
        self.axes: AxisMap = parse_frame(opts.frame or ROS_DEFAULT_FRAME)
        self.sha256 = source_sha256(self.path)
        try:
            self._bag = _Bag(self.path, form)
        except Exception as exc:  # rosbags raises its own errors, and KeyError, for bad bags
            raise DumpFormatError(f"{self.path.name}: not a readable {form} ({exc})") from None
        try:
            self._imu = self._connections(opts.topic, IMU_TYPE, "--topic")
            self._temp = (self._connections(opts.temperature_topic, TEMPERATURE_TYPE,
                                            "--temperature-topic")
                          if opts.temperature_topic is not None else [])
            self.topic = self._imu[0].topic
            self._messages_read = 0
            self._temperature = self._pass1_temperature()
            self.findings: TimeFindings = self._pass1()
        except BaseException:
            self.close()
            raise

    # --- the topics -------------------------------------------------------------------------

    def _connections(self, topic: str | None, msgtype: str, option: str) -> list:
        conns = self._bag.connections
        typed = sorted({c.topic for c in conns if c.msgtype == msgtype})
        listing = ", ".join(f"{t} ({m})" for t, m in sorted({(c.topic, c.msgtype)
                                                                for c in conns})) or "none"
        name = self.path.name
        if topic is None:
            if not typed:
                raise DumpFormatError(f"{name}: no {msgtype} topic (topics: {listing})")
            if len(typed) > 1:
                raise DumpFormatError(f"{name}: several {msgtype} topics ({', '.join(typed)}): "
                                      f"choose one with {option}")
            topic = typed[0]
        chosen = [c for c in conns if c.topic == topic]
        if not chosen:
            raise DumpFormatError(f"{name}: {option} {topic}: no such topic (topics: {listing})")
        if any(c.msgtype != msgtype for c in chosen):
            raise DumpFormatError(f"{name}: {option} {topic}: carries {chosen[0].msgtype}, "
                                  f"expected {msgtype}")
        return chosen

    # --- pass 1 -----------------------------------------------------------------------------

    def _stamp(self, raw: bytes | memoryview, log_ns: int) -> int:
        return _stamp_ns(raw, self._bag.is2) if self.options.time == "header" else log_ns

    def _pass1_temperature(self) -> tuple[np.ndarray, np.ndarray]:
        """The temperature series (stamps ns, deg C) in time order (empty without a topic)."""
        stamps, values = array("q"), array("d")
        if not self._temp:  # (no connections would read every topic)
            return np.zeros(0, np.int64), np.zeros(0)
        try:
            for log_ns, raw in self._bag.messages(self._temp):
                stamps.append(self._stamp(raw, log_ns))
                values.append(_temperature_value(raw, self._bag.is2))
        except (struct.error, IndexError):
            raise DumpFormatError(f"{self.path.name}: {self.options.temperature_topic}: message "
                                  f"{len(stamps) + 1}: not a {TEMPERATURE_TYPE}") from None
        t = np.frombuffer(stamps, dtype=np.int64)
        order = np.argsort(t, kind="stable")
        return t[order], np.frombuffer(values, dtype=np.float64)[order]

    def _pass1(self) -> TimeFindings:
        stamps = array("q")
        try:
            for log_ns, raw in self._bag.messages(self._imu):
                stamps.append(self._stamp(raw, log_ns))
        except (struct.error, IndexError):
            raise DumpFormatError(f"{self.path.name}: {self.topic}: message {len(stamps) + 1}: "
                                  "too short for a header stamp") from None
        self._messages_read = len(stamps)
        try:
            return examine_stamps(np.frombuffer(stamps, dtype=np.int64),
                                  name=f"{self.path.name}: {self.topic}", overwrite_input=True)
        except ValueError as exc:
            raise DumpFormatError(str(exc)) from None

    # --- the DumpSamples interface ----------------------------------------------------------

    @property
    def timing(self) -> TimeFindings:
        return self.findings

    def _rows(self) -> Iterator[tuple[float, ...]]:
        """angular velocity and specific force (source axes) of each message, stored order."""
        is2 = self._bag.is2
        for k, (_log, raw) in enumerate(self._bag.messages(self._imu)):
            try:
                yield _imu_values(raw, is2)
            except (ValueError, struct.error) as exc:
                raise DumpFormatError(f"{self.path.name}: {self.topic}: message {k + 1}: not a "
                                      f"{IMU_TYPE} ({exc})") from None

    def _ordered_blocks(self) -> Iterator[np.ndarray]:
        """(m, 6) rows of the kept samples in time order, block by block; a message read ahead
        of its place waits in ``pending`` (as many as the stamps are out of order)."""
        order = self.findings.order
        rows = self._rows()
        n, b = self.n_samples, self._block
        if order is None:
            for a in range(0, n, b):
                m = min(b, n - a)
                yield np.array([next(rows) for _ in range(m)], dtype=np.float64).reshape(m, 6)
            return
        wanted = np.zeros(self._messages_read, dtype=bool)
        wanted[order] = True
        pending: dict[int, tuple[float, ...]] = {}
        read = 0
        for a in range(0, n, b):
            need = order[a:a + b]
            last = int(need.max())
            while read <= last:
                row = next(rows)
                if wanted[read]:
                    pending[read] = row
                read += 1
            yield np.array([pending.pop(int(i)) for i in need], dtype=np.float64).reshape(-1, 6)

    def blocks(self) -> Iterator[ImuRecord]:
        period = self.period_s
        f = self.findings
        t_stamps, t_values = self._temperature
        a = 0
        for rows in self._ordered_blocks():
            m = rows.shape[0]
            stamps = f.stamps_ns[a:a + m]
            yield ImuRecord(
                time_s=stamps / NS_PER_S,
                dtheta_rad=self.axes.to_rfu(_RATE_GYRO.increments(rows[:, :3], period)),
                dv_mps=self.axes.to_rfu(_RATE_ACCEL.increments(rows[:, 3:], period)),
                period_s=period,
                temperature_c=latest_at(t_stamps, t_values, stamps),
                status=np.full(m, STATUS_ALL_VALID, dtype=np.uint16),
                sequence=f.sequence[a:a + m],
            )
            a += m

    def diagnostics(self) -> Diagnostics:
        return self.findings.diagnostics(self._messages_read)

    def fault_times_s(self) -> np.ndarray:
        return self.findings.fault_stamps_ns / NS_PER_S

    def source_record(self) -> dict[str, str]:
        """The ``source`` metadata record: format, topics, time, frame, map, sha256."""
        o = self.options
        rec = {
            "format": str(self.form),
            "name": self.path.name,
            "topic": self.topic,
            "time": o.time,
            "frame": self.axes.frame,
            "axes": self.axes.axes,
            "sha256": self.sha256,
            "attached": "true" if o.attach else "false",
        }
        if o.temperature_topic is not None:
            rec["temperature_topic"] = o.temperature_topic
        return rec

    def attachments(self) -> list[tuple[str, Path]]:
        """(name, path) of the original file(s): a folder's files as ``FOLDER/FILE``."""
        if not self.options.attach:
            return []
        if self.path.is_file():
            return [(self.path.name, self.path)]
        return [(f"{self.path.name}/{p.name}", p)
                for p in sorted(q for q in self.path.iterdir() if q.is_file())]

    def close(self) -> None:
        bag = getattr(self, "_bag", None)
        if bag is not None:
            bag.close()
