"""MCAP archive reader: topics, metadata, attachments, columns decoded by the bulk codec, and a
fast ``/imu/data`` loader (chunks found from the summary's chunk index, decompressed, fixed-size
Message records sliced by numpy; no per-message Python).

The summary, metadata and attachments are read by the mcap library (``get_summary``,
``iter_metadata``, ``iter_attachments``), and each chunk's header by its ``Chunk`` record class.
Only the Message records inside a chunk are sliced by our own code: the library's
``iter_decoded_messages`` + mcap-ros2-support decode a message at a time, far slower than the
read budget (``benchmarks/read_imu.py`` prints both; ``tests/archive/test_reader.py`` checks
our arrays against the library's on the same file). Every chunk's records are checked against
the CRC-32 its header holds (the writer computes it), with ISA-L's crc32 (``isal``), several
times zlib's speed, so that the check costs little of the read. Figures: benchmarks/README.md.

Every damaged or foreign file raises :class:`pipeline.core.errors.ArchiveError` naming the file and
what is wrong (not MCAP, truncated, no summary, missing channel, wrong schema, unordered times,
a chunk whose records do not match their CRC).
"""

from __future__ import annotations

import io
import struct
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import BinaryIO, NamedTuple, TypeVar

import numpy as np
from isal.isal_zlib import crc32
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import McapReader, make_reader
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Chunk,
    ChunkIndex,
    Metadata,
    MetadataIndex,
)
from mcap.stream_reader import StreamReader
from mcap.summary import Summary
from mcap.writer import MCAP0_MAGIC

from pipeline.archive import codec, wire
from pipeline.archive import schemas as sch
from pipeline.archive.timebase import unit_time_s
from pipeline.core import timing
from pipeline.core.errors import ArchiveError
from pipeline.core.model import ImuRecord
from pipeline.core.sequence import unwrap_sequence
from pipeline.core.session import Session
from pipeline.core.units import S_PER_NS
from pipeline.core.vocabulary import (
    IMU_DATA_TOPIC,
    IMU_STATUS_TOPIC,
    IMU_TEMPERATURE_TOPIC,
    SESSION_RECORD,
    STATUS_ALL_VALID,
)

_MCAP_ERRORS = (McapError, ValueError, struct.error, EOFError, StopIteration)
_R = TypeVar("_R", Metadata, Attachment)


class TopicInfo(NamedTuple):
    """One channel of an archive."""

    schema_name: str
    message_count: int


class ArchiveReader:
    """Read an MCAP archive written by :class:`pipeline.archive.writer.ArchiveWriter` (or any
    indexed MCAP with a summary). Opening validates the magic, footer and summary."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        try:
            size = self.path.stat().st_size
            with open(self.path, "rb") as fh:
                head = fh.read(8)
                if head != MCAP0_MAGIC:
                    raise ArchiveError(f"{self.path}: not an MCAP file (no MCAP magic at byte 0)")
                fh.seek(max(0, size - 8))
                if size < 16 + 29 or fh.read(8) != MCAP0_MAGIC:
                    raise ArchiveError(
                        f"{self.path}: truncated MCAP file ({size} bytes, no footer magic at "
                        "the end); the writer did not finish"
                    )
                fh.seek(0)
                summary = make_reader(fh).get_summary()
        except OSError as exc:
            raise ArchiveError(f"{self.path}: cannot read: {exc.strerror or exc}") from None
        except (McapError, ValueError, struct.error, EOFError) as exc:
            raise ArchiveError(f"{self.path}: damaged MCAP summary or footer: {exc!r}") from None
        if summary is None:
            raise ArchiveError(f"{self.path}: MCAP file without a summary section (not indexed)")
        self.summary: Summary = summary
        self._size = size
        self._topic_ids = {ch.topic: cid for cid, ch in summary.channels.items()}

    # --- catalogue ----------------------------------------------------------------------------

    def schema_name(self, topic: str) -> str:
        """Schema name of ``topic``; ArchiveError if the archive has no such channel."""
        cid = self._channel_id(topic)
        schema = self.summary.schemas.get(self.summary.channels[cid].schema_id)
        return schema.name if schema is not None else ""

    def _channel_id(self, topic: str) -> int:
        try:
            return self._topic_ids[topic]
        except KeyError:
            have = ", ".join(sorted(self._topic_ids)) or "none"
            raise ArchiveError(f"{self.path}: no channel {topic} (channels: {have})") from None

    def topics(self) -> dict[str, TopicInfo]:
        """topic -> (schema name, message count), in channel-id order."""
        stats = self.summary.statistics
        counts = stats.channel_message_counts if stats is not None else {}
        out = {}
        for cid in sorted(self.summary.channels):
            ch = self.summary.channels[cid]
            schema = self.summary.schemas.get(ch.schema_id)
            out[ch.topic] = TopicInfo(schema.name if schema else "", int(counts.get(cid, 0)))
        return out

    def time_span_ns(self) -> tuple[int, int]:
        """(first, last) message log time [ns]; (0, 0) without messages."""
        stats = self.summary.statistics
        if stats is None or stats.message_count == 0:
            return (0, 0)
        return (stats.message_start_time, stats.message_end_time)

    def metadata_records(self) -> list[tuple[str, dict[str, str]]]:
        """Every Metadata record as (name, string map), in file order."""
        records = self._library_records(
            lambda r: r.iter_metadata(), self.summary.metadata_indexes, "metadata"
        )
        return [(r.name, dict(r.metadata)) for r in records]

    def metadata(self) -> dict[str, dict[str, str]]:
        """Metadata records by name (a later record of the same name wins)."""
        return dict(self.metadata_records())

    def attachments(self) -> list[Attachment]:
        """Every Attachment record (name, media_type, data, log_time, create_time)."""
        return self._library_records(
            lambda r: r.iter_attachments(), self.summary.attachment_indexes, "attachment"
        )

    def attachment(self, name: str) -> Attachment | None:
        """The first Attachment record named ``name`` (None if there is none), read alone
        through the summary's index: the others (the dump, hundreds of MB for a long record)
        are not read."""
        for ai in self.summary.attachment_indexes:
            if ai.name != name:
                continue
            try:
                with open(self.path, "rb") as fh:
                    fh.seek(ai.offset)
                    record = next(StreamReader(fh, skip_magic=True).records)
            except (*_MCAP_ERRORS, OSError) as exc:
                raise ArchiveError(f"{self.path}: damaged attachment record at byte "
                                   f"{ai.offset}: {exc!r}") from None
            if not isinstance(record, Attachment):
                raise ArchiveError(f"{self.path}: no Attachment record at byte {ai.offset}")
            return record
        return None

    def _library_records(
        self,
        method: Callable[[McapReader], Iterator[_R]],
        indexes: Sequence[MetadataIndex] | Sequence[AttachmentIndex],
        kind: str,
    ) -> list[_R]:
        """Every record the mcap reader's ``method`` yields (it seeks to each through the
        summary's ``indexes``); ArchiveError naming the offset of the one it cannot read."""
        out: list[_R] = []
        try:
            with open(self.path, "rb") as fh:
                for record in method(make_reader(fh)):
                    out.append(record)
        except _MCAP_ERRORS as exc:
            where = f" at byte {indexes[len(out)].offset}" if len(out) < len(indexes) else ""
            raise ArchiveError(f"{self.path}: damaged {kind} record{where}: {exc!r}") from None
        return out

    # --- messages -----------------------------------------------------------------------------

    def chunk_messages(
        self, fh: BinaryIO, index: ChunkIndex, channel_id: int | None = None
    ) -> wire.ChunkMessages:
        """Message records of one chunk (optionally only one channel's) as columns.

        The Chunk record is read by the mcap library's record class; its records are checked
        against the header's CRC (0 = none written, nothing to check)."""
        chunk = self._chunk_at(fh, index)
        where = f"{self.path}: chunk at byte {index.chunk_start_offset}"
        try:
            records = wire.decompress(chunk.compression, chunk.data, chunk.uncompressed_size)
        except Exception as exc:  # zstd/lz4 errors have no common base class
            raise ArchiveError(f"{where}: cannot decompress: {exc}") from None
        if chunk.uncompressed_crc != 0:
            crc = crc32(records)
            if crc != chunk.uncompressed_crc:
                raise ArchiveError(
                    f"{where}: CRC mismatch, records hash to {crc:#010x} but the chunk header "
                    f"says {chunk.uncompressed_crc:#010x} (the file is damaged)"
                )
        try:
            return wire.parse_chunk(records, channel_id)
        except ValueError as exc:
            raise ArchiveError(f"{where}: cannot decode: {exc}") from None

    def _chunk_at(self, fh: BinaryIO, index: ChunkIndex) -> Chunk:
        """The Chunk record the index points to; ArchiveError if it is not there whole."""
        where = f"{self.path}: chunk at byte {index.chunk_start_offset}"
        fh.seek(index.chunk_start_offset)
        raw = fh.read(index.chunk_length)
        if len(raw) != index.chunk_length:
            raise ArchiveError(f"{where}: truncated ({len(raw)} of {index.chunk_length} bytes)")
        if raw[0] != Opcode.CHUNK:
            raise ArchiveError(f"{where}: expected a Chunk record, found opcode {raw[0]:#04x}")
        (length,) = struct.unpack_from("<Q", raw, 1)
        body = io.BytesIO(raw)
        body.seek(9)
        try:
            chunk = Chunk.read(ReadDataStream(body))
        except _MCAP_ERRORS as exc:
            raise ArchiveError(f"{where}: damaged chunk header: {exc!r}") from None
        if 9 + length != index.chunk_length or body.tell() != len(raw):
            raise ArchiveError(
                f"{where}: damaged chunk header: its record is {9 + length} bytes, its fields "
                f"{body.tell()}, the chunk index says {index.chunk_length}"
            )
        return chunk

    def _chunks_of(self, cid: int) -> list[ChunkIndex]:
        chunks = [
            ci
            for ci in self.summary.chunk_indexes
            if cid in ci.message_index_offsets or not ci.message_index_offsets
        ]
        return sorted(chunks, key=lambda ci: (ci.message_start_time, ci.chunk_start_offset))

    def read_raw(self, topic: str) -> wire.ChunkMessages:
        """All messages of ``topic`` in chunk order: log/publish times, sequence, payloads
        ((N, size) uint8 when every payload has one size, else a list of bytes)."""
        cid = self._channel_id(topic)
        parts = []
        with open(self.path, "rb") as fh:
            for ci in self._chunks_of(cid):
                parts.append(self.chunk_messages(fh, ci, cid))
        if not parts:
            empty = np.zeros(0, dtype=np.int64)
            return wire.ChunkMessages(
                empty.astype(np.uint16), empty.astype(np.uint32), empty, empty, []
            )
        arrays = [p.data for p in parts if isinstance(p.data, np.ndarray)]
        if len(arrays) == len(parts) and len({a.shape[1] for a in arrays}) == 1:
            data: np.ndarray | list[bytes] = np.concatenate(arrays)
        else:
            data = [bytes(row) for p in parts for row in p.data]
        return wire.ChunkMessages(
            np.concatenate([p.channel_id for p in parts]),
            np.concatenate([p.sequence for p in parts]),
            np.concatenate([p.log_time_ns for p in parts]),
            np.concatenate([p.publish_time_ns for p in parts]),
            data,
        )

    def read_topic(self, topic: str) -> codec.Columns:
        """Columns of ``topic``: ``log_time_ns``, ``publish_time_ns``, ``sequence`` (uint32),
        then the decoded fields (:mod:`pipeline.archive.codec`), sorted by log time."""
        schema_name = self.schema_name(topic)
        if schema_name not in codec.SPECS:
            raise ArchiveError(f"{self.path}: {topic}: no codec for schema {schema_name!r}")
        raw = self.read_raw(topic)
        order = np.argsort(raw.log_time_ns, kind="stable")
        if (order != np.arange(order.size)).any():
            raw = wire.ChunkMessages(
                raw.channel_id[order],
                raw.sequence[order],
                raw.log_time_ns[order],
                raw.publish_time_ns[order],
                raw.data[order]
                if isinstance(raw.data, np.ndarray)
                else [raw.data[i] for i in order],
            )
        try:
            if isinstance(raw.data, np.ndarray) and schema_name not in codec.VARIABLE:
                fields = codec.decode(schema_name, raw.data)
            else:
                payloads = raw.data if isinstance(raw.data, list) else [bytes(r) for r in raw.data]
                fields = codec.decode_many(schema_name, payloads)
        except ArchiveError as exc:
            raise ArchiveError(f"{self.path}: {topic}: {exc}") from None
        return {
            "log_time_ns": raw.log_time_ns,
            "publish_time_ns": raw.publish_time_ns,
            "sequence": raw.sequence,
            **fields,
        }

    def topic_time_span_ns(self, topic: str) -> tuple[int, int]:
        """(first, last) log time [ns] of the chunks holding ``topic`` (from the chunk index:
        it bounds the channel's own messages; (0, 0) without chunks)."""
        chunks = self._chunks_of(self._channel_id(topic))
        if not chunks:
            return (0, 0)
        return (min(ci.message_start_time for ci in chunks),
                max(ci.message_end_time for ci in chunks))

    def topic_chunks_in_order(self, topic: str) -> bool:
        """True when the chunks holding ``topic`` follow one another in log time (each ends
        at or before the next starts, from the chunk index): :meth:`iter_topic`'s blocks, each
        sorted stably by log time, are then the channel in the order of :meth:`read_topic`'s
        stable sort. Our writer's chunks always are."""
        chunks = self._chunks_of(self._channel_id(topic))
        return all(a.message_end_time <= b.message_start_time
                   for a, b in zip(chunks, chunks[1:], strict=False))

    def iter_topic(self, topic: str, columns: Sequence[str] | None = None
                   ) -> Iterator[codec.Columns]:
        """``topic`` chunk by chunk, in chunk order: each block's ``log_time_ns`` and the
        decoded fields (``columns`` only, when given) of a fixed-layout schema. Memory is one
        chunk's, whatever the record's length; order within and across blocks is the file's."""
        cid = self._channel_id(topic)
        schema_name = self.schema_name(topic)
        if schema_name not in codec.SPECS or schema_name in codec.VARIABLE:
            raise ArchiveError(f"{self.path}: {topic}: no fixed-layout codec for schema "
                               f"{schema_name!r}")
        with open(self.path, "rb") as fh:
            for ci in self._chunks_of(cid):
                msgs = self.chunk_messages(fh, ci, cid)
                if len(msgs.log_time_ns) == 0:
                    continue
                if not isinstance(msgs.data, np.ndarray):
                    raise ArchiveError(f"{self.path}: {topic}: messages of varying size in the "
                                       f"chunk at byte {ci.chunk_start_offset}")
                try:
                    fields = codec.decode(schema_name, msgs.data, columns)
                except ArchiveError as exc:
                    raise ArchiveError(f"{self.path}: {topic}: {exc}") from None
                yield {"log_time_ns": msgs.log_time_ns, **fields}

    def read_imu(self) -> dict[str, np.ndarray]:
        """``/imu/data`` as numpy columns, fast.

        Returns ``log_time_ns`` (N,) int64, ``stamp_ns`` (N,) int64, ``sequence`` (N,) uint32
        (the unit's counter), ``angular_velocity_radps`` and ``linear_acceleration_mps2`` (N, 3)
        float64 mean rates over each sample, body X right, Y forward, Z up. ArchiveError if the
        channel is missing, of another schema, or not strictly increasing in log time.
        """
        cols: dict[str, list[np.ndarray]] = {k: [] for k in _IMU_COLUMNS}
        for block in self.iter_imu():
            for k in _IMU_COLUMNS:
                cols[k].append(block[k])
        if not cols["log_time_ns"]:
            raise ArchiveError(f"{self.path}: {IMU_DATA_TOPIC} has no messages")
        return {k: np.concatenate(v) for k, v in cols.items()}

    def iter_imu(self, min_samples: int = 0,
                 since_ns: int | None = None) -> Iterator[dict[str, np.ndarray]]:
        """``/imu/data`` in blocks of whole MCAP chunks, in log-time order: the columns of
        :meth:`read_imu` for at least ``min_samples`` messages per block (the last block may
        hold fewer; 0: one block per chunk). Memory is that of one block, whatever the record's
        length. Log times are checked strictly increasing across block boundaries too.
        ``since_ns``: chunks whose messages all end before this log time are skipped unread
        (a later pass over a record that was read once already).
        """
        cid = self._channel_id(IMU_DATA_TOPIC)
        if self.schema_name(IMU_DATA_TOPIC) != sch.IMU:
            raise ArchiveError(
                f"{self.path}: {IMU_DATA_TOPIC} has schema {self.schema_name(IMU_DATA_TOPIC)!r}, "
                f"expected {sch.IMU}"
            )
        channel = self.summary.channels[cid]
        schema = self.summary.schemas.get(channel.schema_id)
        encodings = (channel.message_encoding, schema.encoding if schema else "")
        if encodings != (sch.MESSAGE_ENCODING, sch.SCHEMA_ENCODING):
            raise ArchiveError(
                f"{self.path}: {IMU_DATA_TOPIC} has message encoding {encodings[0]!r} and schema "
                f"encoding {encodings[1]!r}, expected {sch.MESSAGE_ENCODING!r} and "
                f"{sch.SCHEMA_ENCODING!r}"
            )
        pending: dict[str, list[np.ndarray]] = {k: [] for k in _IMU_COLUMNS}
        have = 0
        done = 0  # messages yielded so far
        last_ns: int | None = None

        def flush() -> dict[str, np.ndarray]:
            out = {k: (v[0] if len(v) == 1 else np.concatenate(v)) for k, v in pending.items()}
            for v in pending.values():
                v.clear()
            return out

        with open(self.path, "rb") as fh:
            for ci in self._chunks_of(cid):
                if since_ns is not None and ci.message_end_time < since_ns:
                    continue
                msgs = self.chunk_messages(fh, ci, cid)
                if len(msgs.log_time_ns) == 0:
                    continue
                if not isinstance(msgs.data, np.ndarray):
                    raise ArchiveError(
                        f"{self.path}: {IMU_DATA_TOPIC}: messages of varying size in the chunk at "
                        f"byte {ci.chunk_start_offset} (frame_id not constant)"
                    )
                try:
                    fields = codec.decode(
                        sch.IMU, msgs.data, ("angular_velocity", "linear_acceleration")
                    )
                except ArchiveError as exc:
                    raise ArchiveError(f"{self.path}: {IMU_DATA_TOPIC}: {exc}") from None
                t = msgs.log_time_ns
                steps = np.diff(t)
                bad = np.flatnonzero(steps <= 0)
                if last_ns is not None and t[0] <= last_ns:
                    bad, prev, at = np.array([0]), last_ns, int(t[0])
                    i = done + have
                elif bad.size:
                    i = done + have + int(bad[0]) + 1
                    prev, at = int(t[bad[0]]), int(t[bad[0] + 1])
                if bad.size:
                    raise ArchiveError(
                        f"{self.path}: {IMU_DATA_TOPIC}: log times not strictly increasing at "
                        f"message {i} ({prev} ns then {at} ns)"
                    )
                last_ns = int(t[-1])
                pending["log_time_ns"].append(t)
                pending["sequence"].append(msgs.sequence)
                pending["stamp_ns"].append(fields["stamp_ns"])
                pending["angular_velocity_radps"].append(fields["angular_velocity"])
                pending["linear_acceleration_mps2"].append(fields["linear_acceleration"])
                have += len(t)
                if have >= min_samples:
                    done += have
                    have = 0
                    yield flush()
        if have:
            yield flush()

    def session(self) -> Session:
        """The ``session`` metadata record (empty Session when absent)."""
        meta = self.metadata().get(SESSION_RECORD)
        if meta is None:
            return Session()
        try:
            return Session.from_metadata(meta)
        except ValueError as exc:
            raise ArchiveError(f"{self.path}: metadata 'session': {exc}") from None


_IMU_COLUMNS = (
    "log_time_ns",
    "stamp_ns",
    "sequence",
    "angular_velocity_radps",
    "linear_acceleration_mps2",
)


@timing.timed("read")
def read_imu_record(path: Path | str) -> tuple[ImuRecord, Session]:
    """The archive's ``/imu/data`` as an :class:`ImuRecord` and its ``session`` record.

    Increments are mean rates * period; the period is 1 / the session's rate_hz, else the
    median log-time step. ``time_s`` is unit time (log time minus the session's start_utc);
    ``sequence`` the MCAP sequence unwrapped to int64. Temperature NaN and status all-valid
    unless ``/imu/temperature`` and ``/imu/status`` say otherwise (status spans are expanded
    by sequence number).
    """
    reader = ArchiveReader(path)
    session = reader.session()
    log_ns, seq_u32, dtheta, dv = _imu_columns(reader)
    if session.rate_hz:
        period_s = 1.0 / float(session.rate_hz)
    else:
        steps = np.diff(log_ns)
        if steps.size == 0:
            raise ArchiveError(f"{reader.path}: one IMU sample and no rate_hz in 'session'")
        period_s = float(np.median(steps)) * S_PER_NS
    dtheta *= period_s  # mean rates -> increments, in place (the same products)
    dv *= period_s
    time_s = unit_time_s(log_ns, session.start_utc)
    del log_ns
    sequence = unwrap_sequence(seq_u32)
    del seq_u32
    n = len(time_s)
    status = np.full(n, STATUS_ALL_VALID, dtype=np.uint16)
    temperature_c = np.full(n, np.nan)
    topics = reader.topics()
    if IMU_STATUS_TOPIC in topics and topics[IMU_STATUS_TOPIC].schema_name == sch.IMU_STATUS:
        spans = reader.read_topic(IMU_STATUS_TOPIC)
        # each sample takes the status of the last span starting at or before its sequence
        first = unwrap_sequence(spans["sequence_first"])
        k = np.searchsorted(first, sequence, side="right") - 1
        ok = k >= 0
        status[ok] = np.asarray(spans["status"])[k[ok]]
    temperature = topics.get(IMU_TEMPERATURE_TOPIC)
    if temperature is not None and temperature.schema_name == sch.TEMPERATURE:
        temp = reader.read_topic(IMU_TEMPERATURE_TOPIC)
        t_s = unit_time_s(temp["log_time_ns"], session.start_utc)
        if len(t_s):
            temperature_c = np.interp(time_s, t_s, np.asarray(temp["temperature"]))
    record = ImuRecord(
        time_s=time_s,
        dtheta_rad=dtheta,
        dv_mps=dv,
        period_s=period_s,
        temperature_c=temperature_c,
        status=status,
        sequence=sequence,
    )
    return record, session


def _imu_columns(reader: ArchiveReader) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(log_time_ns, sequence u32, angular velocity, linear acceleration) of ``/imu/data``,
    filled block by block into arrays sized from the summary's message count, so the record
    is in memory once (not its blocks and their concatenation: 68 B per sample less at the
    peak); the count missing or wrong, the blocks are concatenated instead."""
    count = reader.topics().get(IMU_DATA_TOPIC)
    n = count.message_count if count is not None else 0
    if n <= 0:
        imu = reader.read_imu()
        return (imu["log_time_ns"], imu["sequence"], imu["angular_velocity_radps"],
                imu["linear_acceleration_mps2"])
    log_ns = np.empty(n, np.int64)
    seq = np.empty(n, np.uint32)
    gyro = np.empty((n, 3))
    accel = np.empty((n, 3))
    at = 0
    for block in reader.iter_imu():
        b = at + len(block["log_time_ns"])
        if b > n:
            raise ArchiveError(f"{reader.path}: {IMU_DATA_TOPIC}: more messages than the summary's "
                               f"count {n}")
        log_ns[at:b] = block["log_time_ns"]
        seq[at:b] = block["sequence"]
        gyro[at:b] = block["angular_velocity_radps"]
        accel[at:b] = block["linear_acceleration_mps2"]
        at = b
    if at == 0:
        raise ArchiveError(f"{reader.path}: {IMU_DATA_TOPIC} has no messages")
    if at != n:
        raise ArchiveError(f"{reader.path}: {IMU_DATA_TOPIC}: {at} messages, the summary "
                           f"counts {n}")
    return log_ns, seq, gyro, accel
