"""The viewer's access to an archive, through :class:`pipeline.archive.reader.ArchiveReader`.

``read_topic(topic)`` returns the decoded columns of :mod:`pipeline.archive.codec` plus
``log_time_ns`` (N,) int64, or None when the archive has no such channel; ``iter_topic``
gives the same columns chunk by chunk (memory: one chunk, whatever the record's length);
``/imu/data`` goes through the reader's fast path (``iter_imu``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from pipeline.archive.codec import Columns
from pipeline.archive.reader import ArchiveReader
from pipeline.core.vocabulary import IMU_DATA_TOPIC


class ArchiveChannels:
    """Read access to one archive; missing channels read as None."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._reader = ArchiveReader(self.path)
        self.topics = self._reader.topics()
        self._metadata: dict[str, dict[str, str]] | None = None

    def metadata(self) -> dict[str, dict[str, str]]:
        """Every metadata record by name (read once; an archive is written once)."""
        if self._metadata is None:
            self._metadata = self._reader.metadata()
        return self._metadata

    def read_topic(self, topic: str) -> Columns | None:
        """Decoded columns of one topic plus ``log_time_ns``; None if the topic is absent."""
        if topic not in self.topics:
            return None
        return self._reader.read_topic(topic)

    def iter_topic(self, topic: str, columns: Sequence[str]) -> Iterator[Columns]:
        """``log_time_ns`` and ``columns`` of a fixed-layout topic in log-time order, chunk by
        chunk (each chunk sorted stably by log time: the order of :meth:`read_topic`); nothing
        if the topic is absent. A channel whose chunks overlap in time (not our writer's) is
        read whole and sorted, one block."""
        if topic not in self.topics:
            return
        if not self._reader.topic_chunks_in_order(topic):
            cols = self._reader.read_topic(topic)
            yield {"log_time_ns": cols["log_time_ns"], **{c: cols[c] for c in columns}}
            return
        for block in self._reader.iter_topic(topic, columns):
            t = block["log_time_ns"]
            if len(t) > 1 and (np.diff(t) < 0).any():
                order = np.argsort(t, kind="stable")
                block = {"log_time_ns": t[order], **{c: block[c][order] for c in columns}}
            yield block

    def first_imu(self) -> dict[str, np.ndarray] | None:
        """The first chunk of ``/imu/data`` (None without one)."""
        return next(self._reader.iter_imu(), None)

    def iter_imu(self) -> Iterator[dict[str, np.ndarray]]:
        """``/imu/data`` in blocks of whole chunks (the reader's :meth:`iter_imu`)."""
        return self._reader.iter_imu(1 << 16)

    def count(self, topic: str) -> int:
        """Messages on ``topic`` (0 when absent), from the summary."""
        info = self.topics.get(topic)
        return info.message_count if info is not None else 0

    def imu_count(self) -> int:
        """Messages on ``/imu/data`` (0 when absent), from the summary."""
        return self.count(IMU_DATA_TOPIC)


@contextlib.contextmanager
def open_archive(path: Path) -> Iterator[ArchiveChannels]:
    """Open ``path`` for reading; ArchiveError if it is not a readable archive."""
    yield ArchiveChannels(Path(path))
