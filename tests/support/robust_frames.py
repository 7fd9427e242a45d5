"""Helpers of the robustness tests: hand-built binary frames with known content.

Frames follow docs/formats.md §1 (52 bytes, little-endian, CRC-32 of bytes 0..47). They
are built here from the spec's dtype, independently of the simulator, so the decoder is checked
against the format rather than against another part of the product.
"""

from __future__ import annotations

import zlib

import numpy as np

from pipeline.core.vocabulary import SYNC
from pipeline.ingest.dumpformat import CRC_SPAN, FRAME_DTYPE, FRAME_SIZE

PERIOD_US = 10_000  # 100 Hz, the unit class's rate


def make_frames(
    sequence: np.ndarray,
    dtheta_rad: np.ndarray,
    dv_mps: np.ndarray,
    *,
    status: np.ndarray | None = None,
    temperature_centi_c: np.ndarray | None = None,
    time_start_us: int = 1_000_000,
) -> np.ndarray:
    """(N,) FRAME_DTYPE inertial frames with valid CRC.

    ``sequence`` is unwrapped (int64) and written modulo 2^32; unit time advances by
    PERIOD_US per sequence step from ``time_start_us``, so no time jump is reported.
    """
    seq = np.asarray(sequence, dtype=np.int64)
    n = seq.size
    fr = np.zeros(n, dtype=FRAME_DTYPE)
    fr["sync"] = np.frombuffer(SYNC, dtype=np.uint8)
    fr["frame_type"] = 1
    fr["version"] = 1
    fr["sequence"] = (seq & 0xFFFFFFFF).astype(np.uint32)
    fr["time_us"] = (time_start_us + (seq - seq[0]) * PERIOD_US).astype(np.uint64) if n else 0
    fr["dtheta_rad"] = np.asarray(dtheta_rad, dtype=np.float32)
    fr["dv_mps"] = np.asarray(dv_mps, dtype=np.float32)
    fr["status"] = 0b111111 if status is None else status
    if temperature_centi_c is not None:
        fr["temperature_centi_c"] = temperature_centi_c
    refresh_crc(fr)
    return fr


def refresh_crc(frames: np.ndarray) -> None:
    """Recompute every frame's CRC-32 in place (zlib.crc32 of bytes 0..47)."""
    raw = frames.tobytes()
    frames["crc32"] = [
        zlib.crc32(raw[i : i + CRC_SPAN]) for i in range(0, len(frames) * FRAME_SIZE, FRAME_SIZE)
    ]


def frame_bytes(frames: np.ndarray) -> list[bytes]:
    """Each frame's 52 bytes."""
    raw = frames.tobytes()
    return [raw[i : i + FRAME_SIZE] for i in range(0, len(raw), FRAME_SIZE)]
