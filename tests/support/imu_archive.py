"""A test helper: an ImuRecord written as a raw archive with small chunks (real MCAP through
the project's writer), so that passes over it cross many chunk boundaries."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive.timebase import log_time_ns
from pipeline.archive.writer import ArchiveWriter
from pipeline.core.model import ImuRecord
from pipeline.core.session import Session
from pipeline.core.vocabulary import IMU_DATA_TOPIC, IMU_TEMPERATURE_TOPIC, SESSION_RECORD

#: About 110 Imu messages per chunk (each ~360 bytes).
CHUNK_BYTES = 40_000


def write_imu_archive(path: Path, rec: ImuRecord, keep: np.ndarray,
                      session: Session | None = None) -> Path:
    """/imu/data of the samples ``keep`` selects (their sequence numbers kept, so a dropped
    sample is a gap), /imu/temperature at 1 Hz and the session record (rate_hz 100 unless
    ``session`` says more)."""
    t_ns = log_time_ns(rec.time_s[keep], None)
    rate = rec.dtheta_rad[keep] / rec.period_s
    acc = rec.dv_mps[keep] / rec.period_s
    with ArchiveWriter(path, chunk_size=CHUNK_BYTES) as w:
        w.write_messages(IMU_DATA_TOPIC, sch.IMU, t_ns, codec.encode_imu(t_ns, rate, acc),
                         sequence=rec.sequence[keep])
        t_temp = log_time_ns(rec.time_s[::100], None)
        w.write_messages(IMU_TEMPERATURE_TOPIC, sch.TEMPERATURE, t_temp,
                         codec.encode_temperature(t_temp, rec.temperature_c[::100]))
        meta = (session or Session()).merged(Session(rate_hz=1.0 / rec.period_s))
        w.add_metadata(SESSION_RECORD, meta.to_metadata())
    return path
