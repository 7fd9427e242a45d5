"""A small but complete archive written through the real writer (and its truth), for the tests."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive.writer import CHUNK_COMPRESSION, ArchiveWriter
from pipeline.core.vocabulary import LogLevel

RATE_HZ = 100.0
N_IMU = 3000


@dataclass
class Truth:
    path: Path
    log_time_ns: np.ndarray
    sequence: np.ndarray  # unwrapped int64
    gyro_radps: np.ndarray
    accel_mps2: np.ndarray
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, tuple[str, bytes]]
    logs: list[dict[str, object]]


def write_sample_archive(path: Path, *, chunk_size: int = 64 << 10,
                         compression: str = CHUNK_COMPRESSION, dump: Path | None = None) -> Truth:
    """The sample archive and its truth; ``dump``: a file also attached, streamed in blocks."""
    rng = np.random.default_rng(7)
    # unit sequence crossing the u32 wrap, with a gap of 5 samples (time jumps by 5 periods)
    seq = np.arange(N_IMU, dtype=np.int64) + (2**32 - 1000)
    seq[2000:] += 5
    log_time = (seq - seq[0] + 1) * 10_000_000 + 123  # 100 Hz, odd offset in ns
    gyro = rng.normal(0, 1e-4, (N_IMU, 3)) + [1e-5, 5e-5, 6e-5]
    accel = rng.normal(0, 1e-3, (N_IMU, 3)) + [0.0, 0.0, 9.8155]
    logs = [
        {
            "t": int(log_time[1999]),
            "function": "gap",
            "msg": "gap of 5 samples at byte 104000",
            "file": "unit.bin",
            "line": 0,
        },
        {
            "t": int(log_time[10]),
            "function": "crc_error",
            "msg": "CRC error at byte 572",
            "file": "unit.bin",
            "line": 0,
        },
        {
            "t": int(log_time[11]),
            "function": "crc_error",
            "msg": "CRC error at byte 624",
            "file": "unit.bin",
            "line": 0,
        },
    ]
    metadata = {
        "session": {
            "unit": "BINS-TEK",
            "serial": "0173",
            "latitude_deg": "55.7558",
            "rate_hz": repr(RATE_HZ),
            "heading_ref_deg": "0.0",
        },
        "truth": {"bias_x_dph": "0.1", "note": "ünïcode ok"},
    }
    attachments = {
        "unit.bin": ("application/octet-stream", bytes(rng.integers(0, 256, 5000, dtype=np.uint8))),
        "passport_before.toml": ("application/toml", b"[gyro]\nbias_dph = [0.0, 0.0, 0.0]\n"),
    }
    with ArchiveWriter(path, chunk_size=chunk_size, compression=compression) as w:
        w.write_messages(
            "/imu/data", sch.IMU, log_time, codec.encode_imu(log_time, gyro, accel), sequence=seq
        )
        sec = log_time[99::100]
        w.write_messages(
            "/imu/temperature",
            sch.TEMPERATURE,
            sec,
            codec.encode_temperature(sec, 30.0 + 0.01 * np.arange(len(sec))),
        )
        w.write_messages(
            "/imu/status",
            sch.IMU_STATUS,
            log_time[[0, 1500]],
            codec.encode_imu_status(
                log_time[[0, 1500]], [63, 63 | 256], seq[[0, 1500]], seq[[1499, -1]], [1500, 1500]
            ),
        )
        w.write_messages(
            "/ingest/log",
            sch.LOG,
            [e["t"] for e in logs],
            [
                codec.encode_log(
                    e["t"],
                    level=LogLevel.WARN,
                    name="ingest",
                    msg=e["msg"],
                    file=e["file"],
                    function=e["function"],
                    line=e["line"],
                )
                for e in logs
            ],
        )
        for name, data in metadata.items():
            w.add_metadata(name, data)
        for name, (media, data) in attachments.items():
            w.add_attachment(name, data, media, log_time_ns=5)
        if dump is not None:
            w.add_attachment_file(dump.name, dump, block_bytes=1000)
    logs.sort(key=lambda e: e["t"])
    return Truth(path, log_time, seq, gyro, accel, metadata, attachments, logs)
