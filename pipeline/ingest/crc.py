"""Vectorised CRC-32 (IEEE 802.3, the same as :func:`zlib.crc32`) over many equal-length rows.

Slice-by-4 table method applied to whole columns: one numpy pass per 32-bit word of the row,
so checking every candidate frame of a dump costs 12 array passes, not one call per frame.
"""

from __future__ import annotations

import numpy as np

_POLY = np.uint32(0xEDB88320)


def _tables() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t0 = np.arange(256, dtype=np.uint32)
    for _ in range(8):
        t0 = np.where(t0 & np.uint32(1), (t0 >> np.uint32(1)) ^ _POLY, t0 >> np.uint32(1))
    t0 = t0.astype(np.uint32)
    t1 = (t0 >> np.uint32(8)) ^ t0[t0 & np.uint32(0xFF)]
    t2 = (t1 >> np.uint32(8)) ^ t0[t1 & np.uint32(0xFF)]
    t3 = (t2 >> np.uint32(8)) ^ t0[t2 & np.uint32(0xFF)]
    return t0, t1, t2, t3


_T0, _T1, _T2, _T3 = _tables()


def crc32_rows(words: np.ndarray) -> np.ndarray:
    """CRC-32 of each row of ``words``, (M, K) little-endian uint32 words (4K bytes a row).

    Returns (M,) uint32, equal to ``zlib.crc32(row_bytes)`` for every row.
    """
    words = np.asarray(words)
    if words.dtype != np.dtype("<u4") or words.ndim != 2:
        raise ValueError(f"crc32_rows: expected (M, K) <u4 words, got {words.dtype} {words.shape}")
    crc = np.full(words.shape[0], 0xFFFFFFFF, dtype=np.uint32)
    ff = np.uint32(0xFF)
    for k in range(words.shape[1]):
        crc ^= words[:, k]
        crc = (
            _T3[crc & ff]
            ^ _T2[(crc >> np.uint32(8)) & ff]
            ^ _T1[(crc >> np.uint32(16)) & ff]
            ^ _T0[crc >> np.uint32(24)]
        )
    return crc ^ np.uint32(0xFFFFFFFF)
