"""CRC-32 (IEEE 802.3, the same as :func:`zlib.crc32`) of many equal-length rows at once.

Slice-by-4 tables, one 32-bit word of a row per step, in one jitted loop over the rows. Why our
own and not ``zlib.crc32`` or ISA-L's ``crc32`` per row: a dump holds one candidate frame per
52 bytes and a Python call per frame costs more than the CRC; whole-column numpy passes were
several times slower than this loop. It makes ingest load numba, which process loads anyway,
and ``pipeline run`` was not slower for it (figures: benchmarks/README.md). Checked against
``zlib.crc32`` (tests).
"""

from __future__ import annotations

import numba
import numpy as np

_POLY = np.uint32(0xEDB88320)


def _tables() -> np.ndarray:
    """(4, 256) uint32 slice-by-4 tables of the reflected polynomial."""
    t0 = np.arange(256, dtype=np.uint32)
    for _ in range(8):
        t0 = np.where(t0 & np.uint32(1), (t0 >> np.uint32(1)) ^ _POLY, t0 >> np.uint32(1))
    t0 = t0.astype(np.uint32)
    t1 = (t0 >> np.uint32(8)) ^ t0[t0 & np.uint32(0xFF)]
    t2 = (t1 >> np.uint32(8)) ^ t0[t1 & np.uint32(0xFF)]
    t3 = (t2 >> np.uint32(8)) ^ t0[t2 & np.uint32(0xFF)]
    return np.stack([t0, t1, t2, t3])


_TABLES = _tables()


@numba.njit(cache=True, nogil=True)
def _crc_loop(words: np.ndarray, tables: np.ndarray, out: np.ndarray) -> None:
    t0, t1, t2, t3 = tables[0], tables[1], tables[2], tables[3]
    for i in range(words.shape[0]):
        crc = np.uint32(0xFFFFFFFF)
        for k in range(words.shape[1]):
            crc ^= words[i, k]
            crc = (t3[crc & 0xFF] ^ t2[(crc >> 8) & 0xFF] ^ t1[(crc >> 16) & 0xFF]
                   ^ t0[crc >> 24])
        out[i] = crc ^ np.uint32(0xFFFFFFFF)


def crc32_rows(words: np.ndarray) -> np.ndarray:
    """CRC-32 of each row of ``words``, (M, K) little-endian uint32 words (4K bytes a row).

    Returns (M,) uint32, equal to ``zlib.crc32(row_bytes)`` for every row.
    """
    words = np.asarray(words)
    if words.dtype != np.dtype("<u4") or words.ndim != 2:
        raise ValueError(f"crc32_rows: expected (M, K) <u4 words, got {words.dtype} {words.shape}")
    out = np.empty(words.shape[0], dtype=np.uint32)
    _crc_loop(words, _TABLES, out)
    return out
