"""The viewer's access to an archive, through :class:`pipeline.archive.reader.ArchiveReader`.

``read_topic(topic)`` returns the decoded columns of :mod:`pipeline.archive.codec` plus
``log_time_ns`` (N,) int64, or None when the archive has no such channel; ``/imu/data`` goes
through the reader's fast path and is returned under the same names as the other topics
(``angular_velocity`` [rad/s], ``linear_acceleration`` [m/s^2]).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from pipeline.archive.codec import Columns
from pipeline.archive.reader import ArchiveReader
from pipeline.vocabulary import IMU_DATA_TOPIC


class ArchiveSource:
    """Read access to one archive; missing channels read as None."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._reader = ArchiveReader(self.path)
        self._topics = self._reader.topics()

    def metadata(self) -> dict[str, dict[str, str]]:
        """Every metadata record by name."""
        return self._reader.metadata()

    def read_topic(self, topic: str) -> Columns | None:
        """Decoded columns of one topic plus ``log_time_ns``; None if the topic is absent."""
        if topic not in self._topics:
            return None
        if topic == IMU_DATA_TOPIC:
            imu = self._reader.read_imu()
            return {"log_time_ns": imu["log_time_ns"],
                    "angular_velocity": imu["angular_velocity_radps"],
                    "linear_acceleration": imu["linear_acceleration_mps2"]}
        return self._reader.read_topic(topic)

    def iter_imu(self) -> Iterator[dict[str, np.ndarray]]:
        """``/imu/data`` in blocks of whole chunks (the reader's :meth:`iter_imu`)."""
        return self._reader.iter_imu(1 << 16)

    def imu_count(self) -> int:
        """Messages on ``/imu/data`` (0 when absent), from the summary."""
        info = self._topics.get(IMU_DATA_TOPIC)
        return info.message_count if info is not None else 0


@contextlib.contextmanager
def open_archive(path: Path) -> Iterator[ArchiveSource]:
    """Open ``path`` for reading; ArchiveError if it is not a readable archive."""
    yield ArchiveSource(Path(path))
