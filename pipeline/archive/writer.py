"""MCAP archive writer: ros2 profile, cdr channels, lz4 chunks, full summary, atomic output.

Why not the mcap library's ``Writer.add_message``: a Python call per message costs more than
the ingest budget allows (docs/design.md §3; figures: benchmarks/README.md). Here the Message
records of a chunk are built as one numpy structured array (fixed-size payloads, see
:mod:`pipeline.archive.wire`), compressed (:data:`CHUNK_COMPRESSION`) and written with the
mcap library's own record classes (Header, Schema, Channel, Metadata, Attachment, indexes,
Statistics, Footer) so the file is a standard indexed MCAP. ``benchmarks/read_imu.py`` prints
both timings.

One worker thread compresses each chunk and computes its CRC (two calls that release the GIL
for their whole length) while the caller builds the next; the caller writes the compressed
chunks in order, and whatever else it writes waits for them first (``_out``): the file is byte
for byte what one thread writes (tests). It shortens a long ingest by about a sixth (figures:
benchmarks/README.md).

The file is kept out of the page cache as it grows (:class:`pipeline.core.fileio.DropBehind`): an
archive is written once and synced before its rename, and pages left in the cache made long
runs much slower on the target machine (figures: benchmarks/README.md).

Layout: every ``write_messages`` call produces its own chunks (one channel each, messages in
log-time order); chunks of different channels may overlap in time, which MCAP allows and indexed
readers merge. Each chunk is followed by its MessageIndex record; the summary holds the schemas,
channels, statistics, chunk, attachment and metadata indexes and the summary offsets.
"""

from __future__ import annotations

import collections
import concurrent.futures
import contextlib
import struct
from collections.abc import Collection, Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, BinaryIO

import numpy as np
import zstandard
from isal.isal_zlib import crc32
from lz4.frame import compress as _lz4_compress
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC

from pipeline import __version__
from pipeline.archive import schemas as sch
from pipeline.archive import wire
from pipeline.core import timing
from pipeline.core.errors import ArchiveError, PipelineError
from pipeline.core.fileio import (
    DROP_BEHIND_WINDOW_BYTES,
    DropBehind,
    atomic_output,
    check_output_path,
    forget_cached,
)
from pipeline.core.sequence import SEQUENCE_MODULUS

if TYPE_CHECKING:  # for annotations; copy_from imports the reader itself when it runs
    from pipeline.archive.reader import ArchiveReader

LIBRARY = f"sins-calibration-pipeline/{__version__}"
#: Uncompressed chunk size target [bytes] and zstd level, measured with benchmarks/read_imu.py:
#: level 1 writes ~1.6x faster than 3 for the same file size (IMU records compress ~6x either
#: way); 1-16 MiB chunks made no difference beyond noise on the shared 2-core machine.
CHUNK_SIZE = 4 << 20
ZSTD_LEVEL = 1
#: Chunk compression of the archives written here ("lz4"; "zstd" on request; every MCAP reader
#: takes either). Measured on 20 chunks (84 MB) of an ingested /imu/data, one core: zstd level 1
#: compresses 7.6x at 0.47 GB/s and decompresses at 0.73 GB/s; lz4 5.4x at 0.72 and 2.3 GB/s.
#: Process reads /imu/data in several passes and a 4 h+ record at 400 Hz does not fit the cache
#: of decoded samples (pipeline.process.passes), so decompression was ~20 % of an 8 h run:
#: ``pipeline run`` of 8 h at 400 Hz went 98.8 -> 90.2 s, the archives 14 % larger.
CHUNK_COMPRESSION = "lz4"
#: Chunks being compressed on the worker thread before the caller waits for the oldest and
#: writes it: the caller builds the next chunk meanwhile (memory: this many chunks, twice).
#: Measured, ingest of 8 h at 400 Hz to disk, interleaved runs: 2 in flight 11.0-12.4 s, 3
#: 9.1-11.1 s, 4 8.7-9.4 s, 6 9.7-10.6 s (three rounds); ``pipeline ingest`` 12.7-14.7 s with 2
#: and 10.2-12.0 s with 4 (three alternating pairs). ``pipeline run``'s peak at 8 h and 400 Hz
#: grew 611-612 -> 627-628 MB (the process stage's); the paper's record, whose peak is the
#: viewer's, 395-401k -> 400-403k KB.
CHUNKS_IN_FLIGHT = 4


class ArchiveWriter:
    """Write an MCAP archive; use as a context manager (the file appears only on success).

    ``with ArchiveWriter(path) as w: w.write_messages(...)``. The output is written to a
    temporary file beside ``path`` and renamed onto it when the block exits without error; an
    existing ``path`` is refused unless ``overwrite``; ``inputs`` are paths the output must not be.
    The file leaves the page cache as it is written, ``drop_behind_bytes`` at a time
    (:class:`pipeline.core.fileio.DropBehind`).
    """

    def __init__(
        self,
        path: Path | str,
        overwrite: bool = False,
        *,
        inputs: Sequence[Path | str] = (),
        chunk_size: int = CHUNK_SIZE,
        zstd_level: int = ZSTD_LEVEL,
        compression: str = CHUNK_COMPRESSION,
        drop_behind_bytes: int = DROP_BEHIND_WINDOW_BYTES,
    ) -> None:
        self.path = Path(path)
        self._drop_behind_bytes = drop_behind_bytes
        self._overwrite = overwrite
        self._inputs = tuple(Path(p) for p in inputs)
        self._chunk_size = chunk_size
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        if compression not in ("lz4", "zstd"):
            raise ValueError(f"chunk compression {compression!r}: expected 'lz4' or 'zstd'")
        #: The compression of the chunks this writer makes ("lz4" or "zstd").
        self.compression = compression
        self._pool: concurrent.futures.ThreadPoolExecutor | None = None
        self._pending: collections.deque[
            tuple[concurrent.futures.Future[tuple[bytes, int]], int,
                  dict[int, tuple[np.ndarray, np.ndarray]]]] = collections.deque()
        self._stack = contextlib.ExitStack()
        self._fh: BinaryIO | None = None
        self._behind: DropBehind | None = None
        self._tmp: Path | None = None
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._topic_ids: dict[str, int] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._counts: dict[int, int] = {}
        self._start_time: int | None = None
        self._end_time = 0
        self._finished = False

    # --- context ------------------------------------------------------------------------------

    @timing.timed("write")
    def __enter__(self) -> ArchiveWriter:
        check_output_path(self.path, inputs=self._inputs, overwrite=self._overwrite)
        tmp = self._tmp = self._stack.enter_context(atomic_output(self.path))
        self._fh = self._stack.enter_context(open(tmp, "wb"))
        self._behind = DropBehind(self._fh.fileno(), self._drop_behind_bytes)
        self._fh.write(MCAP0_MAGIC)
        self._write_record(Header(profile=sch.PROFILE, library=LIBRARY))
        return self

    @timing.timed("write")
    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> bool | None:
        if exc_type is None:
            try:
                self._finish()
            except BaseException as err:  # close and remove the partial file, then re-raise
                self._stack.__exit__(type(err), err, err.__traceback__)
                raise
        return self._stack.__exit__(exc_type, exc, tb)

    @property
    def _out(self) -> BinaryIO:
        """The file, every waiting chunk written to it first (so whatever is written next
        comes after them, as without the worker thread)."""
        if self._fh is None or self._finished:
            raise RuntimeError("ArchiveWriter used outside its with-block")
        self._drain()
        return self._fh

    def _write_record(self, record: McapRecord) -> tuple[int, int]:
        """Write one mcap record object; return (offset, length) in the file."""
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        offset = self._out.tell()
        self._out.write(data)
        return offset, len(data)

    # --- channels -----------------------------------------------------------------------------

    def channel(
        self,
        topic: str,
        schema_name: str,
        *,
        schema_data: bytes | None = None,
        schema_encoding: str = sch.SCHEMA_ENCODING,
        message_encoding: str = sch.MESSAGE_ENCODING,
        metadata: dict[str, str] | None = None,
        channel_id: int | None = None,
    ) -> int:
        """The channel id of ``topic``, registering schema and channel on first use.

        ``schema_data`` defaults to the project's ros2msg text of ``schema_name``.
        """
        if topic in self._topic_ids:
            cid = self._topic_ids[topic]
            have = self._schemas[self._channels[cid].schema_id].name
            if have != schema_name:
                raise ArchiveError(
                    f"{self.path}: topic {topic} already has schema {have}, not {schema_name}"
                )
            return cid
        data = schema_data if schema_data is not None else sch.schema_text(schema_name).encode()
        schema_id = next(
            (
                s.id
                for s in self._schemas.values()
                if (s.name, s.encoding, s.data) == (schema_name, schema_encoding, data)
            ),
            None,
        )
        if schema_id is None:
            schema_id = max(self._schemas, default=0) + 1
            schema = Schema(id=schema_id, name=schema_name, encoding=schema_encoding, data=data)
            self._schemas[schema_id] = schema
            self._write_record(schema)
        if channel_id is None or channel_id in self._channels:
            channel_id = max(self._channels, default=0) + 1
        channel = Channel(
            id=channel_id,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata or {}),
        )
        self._channels[channel_id] = channel
        self._topic_ids[topic] = channel_id
        self._counts[channel_id] = 0
        self._write_record(channel)
        return channel_id

    # --- messages -----------------------------------------------------------------------------

    def write_messages(
        self,
        topic: str,
        schema_name: str,
        log_time_ns: np.ndarray,
        payloads: np.ndarray | Sequence[bytes],
        publish_time_ns: np.ndarray | None = None,
        sequence: np.ndarray | None = None,
    ) -> None:
        """Append N messages to ``topic``.

        ``log_time_ns`` (N,) int64 nanoseconds; ``payloads`` an (N, size) uint8 array of
        encoded messages (see :mod:`pipeline.archive.codec`) or a list of bytes;
        ``publish_time_ns`` defaults to ``log_time_ns``; ``sequence`` (N,) is stored as the
        MCAP u32 sequence (taken modulo 2^32; 0 when None). Messages are stored in log-time
        order (a stable sort if they are not given so).
        """
        cid = self.channel(topic, schema_name)
        log = np.asarray(log_time_ns, dtype=np.int64).reshape(-1)
        n = log.shape[0]
        pub = log if publish_time_ns is None else np.asarray(publish_time_ns, dtype=np.int64)
        if sequence is None:
            seq = np.zeros(n, dtype=np.uint32)
        else:
            seq = (np.asarray(sequence, dtype=np.int64) % SEQUENCE_MODULUS).astype(np.uint32)
        if pub.shape != (n,) or seq.shape != (n,):
            raise ValueError(f"{topic}: publish_time_ns and sequence must be ({n},)")
        if n and log.min() < 0:
            raise ArchiveError(f"{self.path}: {topic}: negative log time {log.min()} ns")
        if isinstance(payloads, np.ndarray):
            data: np.ndarray | list[bytes] = payloads
            if payloads.dtype != np.uint8 or payloads.ndim != 2 or payloads.shape[0] != n:
                raise ValueError(f"{topic}: payloads must be an ({n}, size) uint8 array")
        else:
            data = list(payloads)
            if len(data) != n:
                raise ValueError(f"{topic}: {len(data)} payloads for {n} log times")
            if n and len({len(p) for p in data}) == 1:
                data = np.frombuffer(b"".join(data), dtype=np.uint8).reshape(n, -1)
        if n == 0:
            return
        if (np.diff(log) < 0).any():
            order = np.argsort(log, kind="stable")
            log, pub, seq = log[order], pub[order], seq[order]
            data = data[order] if isinstance(data, np.ndarray) else [data[i] for i in order]
        if isinstance(data, np.ndarray):
            per_chunk = self.messages_per_chunk(data.shape[1])
            for a in range(0, n, per_chunk):
                b = min(n, a + per_chunk)
                records = wire.build_message_records(cid, seq[a:b], log[a:b], pub[a:b], data[a:b])
                offsets = np.arange(b - a, dtype=np.uint64) * np.uint64(records.dtype.itemsize)
                self._write_chunk(records.view(np.uint8).data, {cid: (log[a:b], offsets)})
        else:
            self._write_variable(cid, seq, log, pub, data)

    def messages_per_chunk(self, payload_size: int) -> int:
        """Messages of ``payload_size`` bytes per chunk: :meth:`write_messages` calls of a
        multiple of this many messages give the same chunks as one call of them all (so a
        stream can be written in blocks, byte for byte as if whole)."""
        return max(1, self._chunk_size // (wire.MESSAGE_PREFIX + payload_size))

    def _write_variable(
        self, cid: int, seq: np.ndarray, log: np.ndarray, pub: np.ndarray, data: list[bytes]
    ) -> None:
        head = struct.Struct("<BQHIQQ")
        a = 0
        while a < len(data):
            parts: list[bytes] = []
            offsets: list[int] = []
            size = 0
            b = a
            while b < len(data) and (size < self._chunk_size or b == a):
                payload = data[b]
                offsets.append(size)
                parts.append(
                    head.pack(
                        Opcode.MESSAGE,
                        wire.MESSAGE_FIXED + len(payload),
                        cid,
                        int(seq[b]),
                        int(log[b]),
                        int(pub[b]),
                    )
                )
                parts.append(payload)
                size += wire.MESSAGE_PREFIX + len(payload)
                b += 1
            self._write_chunk(b"".join(parts), {cid: (log[a:b], np.array(offsets))})
            a = b

    def _write_chunk(
        self, records: bytes | memoryview, index: dict[int, tuple[np.ndarray, np.ndarray]]
    ) -> None:
        """Compress one Chunk on the worker thread; write the oldest compressed chunks (with
        their MessageIndex records) while more than :data:`CHUNKS_IN_FLIGHT` are under way."""
        if self._pool is None:
            self._pool = self._stack.enter_context(
                concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="mcap-chunks"))
        self._pending.append((self._pool.submit(self._compress, records), len(records), index))
        while len(self._pending) > CHUNKS_IN_FLIGHT:
            self._write_compressed(*self._pending.popleft())

    def _compress(self, records: bytes | memoryview) -> tuple[bytes, int]:
        """(compressed records, their CRC-32): the worker thread's job, two calls that release
        the GIL for their whole length."""
        if self.compression == "lz4":
            return _lz4_compress(records), crc32(records)
        return self._zstd.compress(records), crc32(records)

    def _drain(self) -> None:
        """Write every chunk under way (before anything else is written to the file)."""
        while self._pending:
            self._write_compressed(*self._pending.popleft())

    def _write_compressed(
        self, job: concurrent.futures.Future[tuple[bytes, int]], size: int,
        index: dict[int, tuple[np.ndarray, np.ndarray]]
    ) -> None:
        """Write one compressed Chunk and its MessageIndex records; note its ChunkIndex."""
        compressed, records_crc = job.result()
        out = self._fh
        assert out is not None
        name = self.compression.encode()
        start = min(int(t[0]) for t, _ in index.values())
        end = max(int(t[-1]) for t, _ in index.values())
        chunk_offset = out.tell()
        body_len = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(compressed)
        out.write(
            struct.pack(
                f"<BQQQQII{len(name)}sQ",
                Opcode.CHUNK,
                body_len,
                start,
                end,
                size,
                records_crc,
                len(name),
                name,
                len(compressed),
            )
        )
        out.write(compressed)
        chunk_length = out.tell() - chunk_offset
        mi_offsets: dict[int, int] = {}
        mi_start = out.tell()
        for cid, (log, offsets) in index.items():
            mi_offsets[cid] = out.tell()
            out.write(wire.message_index_record(cid, log, offsets))
            self._counts[cid] = self._counts.get(cid, 0) + len(log)
        self._note_chunk(
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=chunk_offset,
                chunk_length=chunk_length,
                message_index_offsets=mi_offsets,
                message_index_length=out.tell() - mi_start,
                compression=self.compression,
                compressed_size=len(compressed),
                uncompressed_size=size,
            )
        )
        self._written(out)

    def _written(self, out: BinaryIO) -> None:
        """Bulk bytes (a chunk, an attachment block) are written: keep the page cache behind."""
        assert self._behind is not None  # set with _fh by __enter__
        self._behind.advance(out.tell())

    def _note_chunk(self, index: ChunkIndex) -> None:
        self._chunk_indexes.append(index)
        if self._start_time is None or index.message_start_time < self._start_time:
            self._start_time = index.message_start_time
        self._end_time = max(self._end_time, index.message_end_time)

    # --- metadata and attachments -----------------------------------------------------------

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A Metadata record (string map), indexed in the summary."""
        bad = [k for k, v in data.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise PipelineError(f"metadata {name!r}: keys and values must be strings: {bad}")
        offset, length = self._write_record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def add_attachment(
        self,
        name: str,
        data: bytes,
        media_type: str = "application/octet-stream",
        log_time_ns: int = 0,
        create_time_ns: int = 0,
    ) -> None:
        """An Attachment record (bytes stored as given, CRC-32 checked), indexed in the summary."""
        att = Attachment(
            create_time=create_time_ns,
            log_time=log_time_ns,
            name=name,
            media_type=media_type,
            data=bytes(data),
        )
        offset, length = self._write_record(att)
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=offset,
                length=length,
                create_time=create_time_ns,
                log_time=log_time_ns,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )

    def add_attachment_file(
        self,
        name: str,
        source: Path | str,
        media_type: str = "application/octet-stream",
        log_time_ns: int = 0,
        create_time_ns: int = 0,
        block_bytes: int = 1 << 24,
    ) -> None:
        """An Attachment record holding the bytes of the file ``source``, streamed in blocks of
        ``block_bytes`` with its CRC-32 computed as they pass (memory: one block, not the file;
        the record is byte for byte what :meth:`add_attachment` writes for the same bytes)."""
        source = Path(source)
        with open(source, "rb") as fh:
            self._stream_attachment(name, media_type, log_time_ns, create_time_ns, fh,
                                    source.stat().st_size, block_bytes, str(source),
                                    forget_read=False)

    def _stream_attachment(self, name: str, media_type: str, log_time_ns: int,
                           create_time_ns: int, fh: BinaryIO, size: int, block_bytes: int,
                           where: str, *, forget_read: bool) -> int:
        """Write an Attachment record whose data are the next ``size`` bytes of ``fh``;
        return its CRC-32 (over every field before it, as the MCAP record defines).
        ``forget_read``: drop each block read from the page cache (a source archive's
        attachment, read once; not a user's file)."""
        name_b, media_b = name.encode(), media_type.encode()
        head = (struct.pack("<QQ", log_time_ns, create_time_ns)
                + struct.pack("<I", len(name_b)) + name_b
                + struct.pack("<I", len(media_b)) + media_b
                + struct.pack("<Q", size))
        body_len = len(head) + size + 4
        offset = self._out.tell()
        self._out.write(struct.pack("<BQ", Opcode.ATTACHMENT, body_len))
        self._out.write(head)
        crc = crc32(head)
        left = size
        while left > 0:
            block = fh.read(min(block_bytes, left))
            if not block:
                raise ArchiveError(f"{where}: {name}: {size - left} of {size} attachment bytes "
                                   "read (truncated or changed while being copied)")
            if forget_read:  # after the check: a length of 0 would mean "to the end of the file"
                forget_cached(fh.fileno(), fh.tell() - len(block), len(block))
            crc = crc32(block, crc)
            self._out.write(block)
            self._written(self._out)
            left -= len(block)
        self._out.write(struct.pack("<I", crc))
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=offset,
                length=self._out.tell() - offset,
                create_time=create_time_ns,
                log_time=log_time_ns,
                data_size=size,
                name=name,
                media_type=media_type,
            )
        )
        return crc

    # --- copy ---------------------------------------------------------------------------------

    def copy_from(
        self,
        source: Path | str,
        *,
        topics: Collection[str] | None = None,
        metadata: bool | Collection[str] = True,
        attachments: bool | Collection[str] = True,
    ) -> None:
        """Copy channels (all, or ``topics``), metadata and attachments of another archive.

        Chunks holding only copied channels whose ids are kept are copied as compressed bytes,
        without decoding. ``metadata`` / ``attachments``: True (all), False (none) or the names
        to copy. Call it first, so channel ids can be kept.
        """
        from pipeline.archive.reader import ArchiveReader

        src = ArchiveReader(source)
        summary = src.summary
        chosen = {
            cid: ch for cid, ch in summary.channels.items() if topics is None or ch.topic in topics
        }
        if topics is not None:
            missing = set(topics) - {ch.topic for ch in chosen.values()}
            if missing:
                raise ArchiveError(f"{source}: no channel {sorted(missing)} to copy")
        mapping: dict[int, int] = {}
        for cid, ch in chosen.items():
            if ch.topic in self._topic_ids:
                raise ArchiveError(f"{self.path}: topic {ch.topic} exists; cannot copy it again")
            schema = summary.schemas.get(ch.schema_id)
            if schema is None:
                raise ArchiveError(f"{source}: channel {ch.topic} has no schema")
            mapping[cid] = self.channel(
                ch.topic,
                schema.name,
                schema_data=schema.data,
                schema_encoding=schema.encoding,
                message_encoding=ch.message_encoding,
                metadata=dict(ch.metadata),
                channel_id=cid,
            )
        with open(src.path, "rb") as fh:
            for ci in summary.chunk_indexes:
                cids = set(ci.message_index_offsets)  # empty: unknown until decompressed
                if cids and not cids & set(chosen):
                    continue
                if cids and cids <= set(chosen) and all(mapping[c] == c for c in cids):
                    self._copy_chunk_verbatim(fh, ci)
                else:
                    self._copy_chunk_decoded(src, fh, ci, mapping)
        if metadata:
            for name, data in src.metadata_records():
                if metadata is True or name in metadata:
                    self.add_metadata(name, data)
        if attachments:
            with open(src.path, "rb") as fh:
                for ai in summary.attachment_indexes:
                    if attachments is True or ai.name in attachments:
                        self._copy_attachment(fh, ai, str(src.path))

    def _copy_attachment(self, fh: BinaryIO, ai: AttachmentIndex, where: str) -> None:
        """Stream one attachment of the source archive ``fh`` into this one (memory: one
        block, not the attachment), checking the source record's CRC-32 as it passes."""
        fh.seek(ai.offset)
        head = fh.read(9 + 16)
        if len(head) != 25 or head[0] != Opcode.ATTACHMENT:
            raise ArchiveError(f"{where}: no Attachment record at byte {ai.offset}")
        log_time, create_time = struct.unpack_from("<QQ", head, 9)
        name = _read_string(fh, where)
        media_type = _read_string(fh, where)
        (size,) = struct.unpack("<Q", fh.read(8))
        crc = self._stream_attachment(name, media_type, log_time, create_time, fh, size,
                                      1 << 24, where, forget_read=True)
        stored = fh.read(4)
        if len(stored) != 4 or struct.unpack("<I", stored)[0] not in (0, crc):
            raise ArchiveError(f"{where}: attachment {name!r} at byte {ai.offset}: CRC-32 "
                               "mismatch (damaged archive)")

    def _copy_chunk_verbatim(self, fh: BinaryIO, ci: ChunkIndex) -> None:
        fh.seek(ci.chunk_start_offset)
        chunk = fh.read(ci.chunk_length + ci.message_index_length)
        if len(chunk) != ci.chunk_length + ci.message_index_length:
            raise ArchiveError(f"{fh.name}: chunk at offset {ci.chunk_start_offset} truncated")
        new_start = self._out.tell()
        self._out.write(chunk)
        self._written(self._out)
        shift = new_start - ci.chunk_start_offset
        mv = memoryview(chunk)
        for cid, off in ci.message_index_offsets.items():
            rel = off - ci.chunk_start_offset
            (records_length,) = struct.unpack_from("<I", mv, rel + 11)
            self._counts[cid] = self._counts.get(cid, 0) + records_length // 16
        self._note_chunk(
            ChunkIndex(
                message_start_time=ci.message_start_time,
                message_end_time=ci.message_end_time,
                chunk_start_offset=new_start,
                chunk_length=ci.chunk_length,
                message_index_offsets={c: o + shift for c, o in ci.message_index_offsets.items()},
                message_index_length=ci.message_index_length,
                compression=ci.compression,
                compressed_size=ci.compressed_size,
                uncompressed_size=ci.uncompressed_size,
            )
        )

    def _copy_chunk_decoded(
        self, src: ArchiveReader, fh: BinaryIO, ci: ChunkIndex, mapping: dict[int, int]
    ) -> None:
        msgs = src.chunk_messages(fh, ci)
        for old, new in mapping.items():
            keep = np.flatnonzero(msgs.channel_id == old)
            if keep.size == 0:
                continue
            ch = self._channels[new]
            data = (
                msgs.data[keep]
                if isinstance(msgs.data, np.ndarray)
                else [msgs.data[i] for i in keep]
            )
            self.write_messages(
                ch.topic,
                self._schemas[ch.schema_id].name,
                msgs.log_time_ns[keep],
                data,
                msgs.publish_time_ns[keep],
                msgs.sequence[keep],
            )

    # --- summary ------------------------------------------------------------------------------

    @contextlib.contextmanager
    def snapshot(self) -> Iterator[Path]:
        """Yield the path of the output as written so far, made a complete MCAP (DataEnd,
        summary, footer) that any reader can open; on exit those records are cut off again and
        writing goes on where it stopped (the final file is byte for byte what it would be
        without the snapshot).

        ``pipeline process`` makes the certificate from a snapshot and then attaches it to the
        same file: attaching it afterwards meant rewriting the whole archive. The path is a
        temporary file beside the output; read it only inside the with-block.
        """
        out = self._out
        end = out.tell()
        self._write_summary()
        out.flush()
        try:
            assert self._tmp is not None  # set by __enter__, as _out is
            yield self._tmp
        finally:
            out.seek(end)
            out.truncate()

    def _finish(self) -> None:
        self._write_summary()
        self._out.flush()
        self._finished = True

    def _write_summary(self) -> None:
        """DataEnd, the summary section (from what the writer has recorded), Footer, magic."""
        out = self._out
        self._write_record(DataEnd(data_section_crc=0))
        summary_start = out.tell()
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, items: Sequence[McapRecord]) -> None:
            if not items:
                return
            start = builder.count
            for item in items:
                item.write(builder)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + start,
                    group_length=builder.count - start,
                )
            )

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        stats = Statistics(
            message_count=sum(self._counts.values()),
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time or 0,
            message_end_time=self._end_time,
            channel_message_counts=dict(self._counts),
        )
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + builder.count
        for so in offsets:
            so.write(builder)
        summary = builder.end()
        crc = crc32(summary)
        crc = crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc
        )
        out.write(summary)
        self._write_record(
            Footer(
                summary_start=summary_start,
                summary_offset_start=summary_offset_start,
                summary_crc=crc,
            )
        )
        out.write(MCAP0_MAGIC)


class ChannelStream:
    """One channel's messages given block by block and written in whole chunks: each block's
    whole chunks go out from the block itself (no copy), the few messages short of a chunk wait
    for the next block or :meth:`close`. The chunks are those of one
    :meth:`ArchiveWriter.write_messages` call with every message (its chunks hold
    :meth:`ArchiveWriter.messages_per_chunk` messages each), so a stream is written byte for
    byte as if whole, in the memory of a block. The channel is registered at once (channel ids
    in the order streams are made); fixed-size payloads only."""

    def __init__(self, w: ArchiveWriter, topic: str, schema_name: str) -> None:
        self._w, self.topic, self.schema_name = w, topic, schema_name
        w.channel(topic, schema_name)
        self._carry: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._per = 0

    def _write(self, log: np.ndarray, data: np.ndarray, seq: np.ndarray) -> None:
        self._w.write_messages(self.topic, self.schema_name, log, data, sequence=seq)

    def add(self, log_time_ns: np.ndarray, payloads: np.ndarray,
            sequence: np.ndarray | None = None) -> None:
        """The next messages, in log-time order: (N,) log times [ns], (N, size) uint8 encoded
        payloads, (N,) sequence numbers (0 when None, as write_messages)."""
        log = np.asarray(log_time_ns, dtype=np.int64).reshape(-1)
        n = len(log)
        if n == 0:
            return
        seq = np.zeros(n, np.int64) if sequence is None else np.asarray(sequence)
        if not self._per:
            self._per = self._w.messages_per_chunk(payloads.shape[1])
        per = self._per
        start = 0
        if self._carry is not None:  # complete the waiting chunk first
            c_log, c_data, c_seq = self._carry
            start = min(per - c_log.size, n)
            c_log = np.concatenate([c_log, log[:start]])
            c_data = np.concatenate([c_data, payloads[:start]])
            c_seq = np.concatenate([c_seq, seq[:start]])
            self._carry = None
            if c_log.size < per:
                self._carry = (c_log, c_data, c_seq)
                return
            self._write(c_log, c_data, c_seq)
        whole = start + (n - start) // per * per
        if whole > start:
            self._write(log[start:whole], payloads[start:whole], seq[start:whole])
        if whole < n:
            self._carry = (log[whole:].copy(), payloads[whole:].copy(), seq[whole:].copy())

    def close(self) -> None:
        """Write the messages still waiting."""
        if self._carry is not None:
            self._write(*self._carry)
            self._carry = None


def _read_string(fh: BinaryIO, where: str) -> str:
    """One MCAP string (u32 length, UTF-8 bytes) from ``fh``."""
    raw = fh.read(4)
    if len(raw) != 4:
        raise ArchiveError(f"{where}: truncated attachment record")
    (length,) = struct.unpack("<I", raw)
    text = fh.read(length)
    if len(text) != length:
        raise ArchiveError(f"{where}: truncated attachment record")
    return text.decode()
