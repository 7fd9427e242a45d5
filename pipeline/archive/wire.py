"""Low-level MCAP record layouts shared by the archive writer and reader (numpy, no per-record
Python on the fast paths).

A Message record is ``opcode 0x05, u64 length, u16 channel_id, u32 sequence, u64 log_time,
u64 publish_time, data``; with a fixed payload size ``n`` every record is ``31 + n`` bytes, so
the records of a chunk are one packed structured array.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import zstandard
from lz4.frame import decompress as _lz4_decompress
from mcap.opcode import Opcode

MESSAGE_PREFIX = 31  # opcode (1) + length (8) + channel (2) + sequence (4) + log (8) + publish (8)
MESSAGE_FIXED = 22  # the record body before the data

_ZSTD_D = zstandard.ZstdDecompressor()


def message_dtype(payload_size: int) -> np.dtype:
    """Packed dtype of one Message record with a payload of ``payload_size`` bytes."""
    return np.dtype(
        [
            ("opcode", "u1"),
            ("length", "<u8"),
            ("channel_id", "<u2"),
            ("sequence", "<u4"),
            ("log_time", "<u8"),
            ("publish_time", "<u8"),
            ("data", "u1", (payload_size,)),
        ]
    )


def build_message_records(
    channel_id: int,
    sequence: np.ndarray,
    log_time_ns: np.ndarray,
    publish_time_ns: np.ndarray,
    payloads: np.ndarray,
) -> np.ndarray:
    """(N,) structured array of Message records for fixed-size payloads (N, size) uint8."""
    n, size = payloads.shape
    rec = np.empty(n, dtype=message_dtype(size))
    rec["opcode"] = Opcode.MESSAGE
    rec["length"] = MESSAGE_FIXED + size
    rec["channel_id"] = channel_id
    rec["sequence"] = sequence
    rec["log_time"] = log_time_ns
    rec["publish_time"] = publish_time_ns
    rec["data"] = payloads
    return rec


def message_index_record(channel_id: int, log_time_ns: np.ndarray, offsets: np.ndarray) -> bytes:
    """A MessageIndex record: (log_time, offset in the uncompressed chunk) per message."""
    n = len(log_time_ns)
    pairs = np.empty((n, 2), dtype="<u8")
    pairs[:, 0] = log_time_ns
    pairs[:, 1] = offsets
    head = np.zeros(1, dtype=[("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("rl", "<u4")])
    head["op"] = Opcode.MESSAGE_INDEX
    head["len"] = 6 + 16 * n
    head["ch"] = channel_id
    head["rl"] = 16 * n
    return head.tobytes() + pairs.tobytes()


def decompress(compression: str, data: bytes, uncompressed_size: int) -> bytes:
    """The records of a chunk; ValueError for an unknown compression or a wrong size."""
    if compression == "":
        out = data
    elif compression == "zstd":
        out = _ZSTD_D.decompress(data, max_output_size=uncompressed_size)
    elif compression == "lz4":
        out = _lz4_decompress(data)
    else:
        raise ValueError(f"unknown chunk compression {compression!r}")
    if len(out) != uncompressed_size:
        raise ValueError(f"chunk decompressed to {len(out)} bytes, index says {uncompressed_size}")
    return out


@dataclass
class ChunkMessages:
    """The Message records of one chunk as columns; ``data`` is (N, size) when fixed-size,
    else a list of bytes."""

    channel_id: np.ndarray
    sequence: np.ndarray
    log_time_ns: np.ndarray
    publish_time_ns: np.ndarray
    data: np.ndarray | list[bytes]


def parse_chunk(records: bytes, channel_id: int | None = None) -> ChunkMessages:
    """Message records of a decompressed chunk (other record kinds skipped).

    Fast path: if the chunk is only Message records of one size, one strided view. Otherwise a
    walk record by record. ``channel_id`` keeps only that channel's messages. ValueError for a
    record running past the end of the chunk.
    """
    buf = np.frombuffer(records, dtype=np.uint8)
    if buf.size >= MESSAGE_PREFIX and buf[0] == Opcode.MESSAGE:
        length = int(buf[1:9].view("<u8")[0])
        rsize = 9 + length
        if length >= MESSAGE_FIXED and buf.size % rsize == 0:
            rec = buf.view(message_dtype(length - MESSAGE_FIXED))
            if (rec["opcode"] == Opcode.MESSAGE).all() and (rec["length"] == length).all():
                if channel_id is not None:
                    keep = rec["channel_id"] == channel_id
                    if not keep.all():  # one-channel chunks (ours) stay a view, no copy
                        rec = rec[keep]
                return ChunkMessages(
                    rec["channel_id"].astype(np.uint16),
                    rec["sequence"].astype(np.uint32),
                    rec["log_time"].astype(np.int64),
                    rec["publish_time"].astype(np.int64),
                    rec["data"],
                )
    return _walk_chunk(records, channel_id)


def _walk_chunk(records: bytes, channel_id: int | None) -> ChunkMessages:
    import struct

    head = struct.Struct("<BQ")
    body = struct.Struct("<HIQQ")
    pos, end = 0, len(records)
    ch, seq, log, pub, data = [], [], [], [], []
    mv = memoryview(records)
    while pos < end:
        if pos + 9 > end:
            raise ValueError(f"record header at chunk offset {pos} runs past the chunk end")
        op, length = head.unpack_from(records, pos)
        start, stop = pos + 9, pos + 9 + length
        if stop > end:
            raise ValueError(f"record at chunk offset {pos} runs past the chunk end")
        if op == Opcode.MESSAGE:
            c, s, lt, pt = body.unpack_from(records, start)
            if channel_id is None or c == channel_id:
                ch.append(c)
                seq.append(s)
                log.append(lt)
                pub.append(pt)
                data.append(bytes(mv[start + MESSAGE_FIXED : stop]))
        pos = stop
    payloads: np.ndarray | list[bytes] = data
    if data and len({len(d) for d in data}) == 1:
        # one payload size, as in the fast path: (N, size) uint8, whatever other records (a
        # Schema or Channel the mcap library's Writer repeats inside chunks) sat between them
        payloads = np.frombuffer(b"".join(data), dtype=np.uint8).reshape(len(data), -1)
    return ChunkMessages(
        np.array(ch, dtype=np.uint16),
        np.array(seq, dtype=np.uint32),
        np.array(log, dtype=np.int64),
        np.array(pub, dtype=np.int64),
        payloads,
    )
