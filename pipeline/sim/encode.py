"""The simulated record as each dump form writes it: binary frames (with faults) and the
vendor text export (docs/formats.md §1, §2)."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np

from pipeline.core.errors import PipelineError
from pipeline.core.fileio import atomic_output
from pipeline.core.model import ImuRecord
from pipeline.core.vocabulary import SYNC
from pipeline.ingest.dumpformat import (
    CRC_SPAN,
    FRAME_DTYPE,
    FRAME_SIZE,
    FRAME_TYPE_INERTIAL,
    PAYLOAD_VERSION,
    TEMPERATURE_LSB_C,
    TEXT_COLUMNS,
)
from pipeline.sim.config import SimConfig
from pipeline.sim.faults import FaultSpec, assemble, flip_bytes, mark_frames, place_events


def record_to_frames(record: ImuRecord) -> np.ndarray:
    """(N,) FRAME_DTYPE array of a record: f32 increments, i16 0.01 deg C, u64 us, u32 sequence.

    The CRC field is left 0 (see :func:`fill_crc`).
    """
    n = len(record)
    frames = np.zeros(n, dtype=FRAME_DTYPE)
    frames["sync"] = np.frombuffer(SYNC, dtype=np.uint8)
    frames["frame_type"] = FRAME_TYPE_INERTIAL
    frames["version"] = PAYLOAD_VERSION
    seq = np.asarray(record.sequence, dtype=np.int64)
    frames["sequence"] = (seq & 0xFFFFFFFF).astype(np.uint32)
    frames["time_us"] = np.rint(np.asarray(record.time_s) * 1e6).astype(np.uint64)
    frames["dtheta_rad"] = record.dtheta_rad.astype(np.float32)
    frames["dv_mps"] = record.dv_mps.astype(np.float32)
    temp = np.nan_to_num(np.asarray(record.temperature_c, float), nan=0.0)
    frames["temperature_centi_c"] = np.clip(np.rint(temp / TEMPERATURE_LSB_C), -32768, 32767)
    frames["status"] = record.status
    return frames


def fill_crc(frames: np.ndarray) -> None:
    """Set each frame's CRC-32 (zlib.crc32 of bytes 0..47) in place."""
    raw = memoryview(frames.tobytes())
    frames["crc32"] = np.fromiter(
        (zlib.crc32(raw[j:j + CRC_SPAN]) for j in range(0, len(frames) * FRAME_SIZE, FRAME_SIZE)),
        dtype=np.uint32, count=len(frames),
    )


def encode_bin(record: ImuRecord, faults: FaultSpec | None = None) -> tuple[bytes, list[dict]]:
    """The bytes of a binary dump of ``record`` with ``faults`` injected, and the fault list.

    Each fault is {kind, offset, seq_first, seq_last, count} with ``kind`` as in
    :class:`pipeline.core.model.Fault`, ``offset`` the byte offset in the returned bytes and
    ``seq_*`` unwrapped record sequence numbers (as in ImuRecord.sequence):

    - garbage: junk at offset 0, count = bytes, no seq.
    - crc_error: the frame at offset has one byte flipped (bytes 16..47); its sample is lost.
    - gap: frames seq_first..seq_last (count) were dropped; offset is the next frame's.
    - duplicate: the frame at offset repeats the previous frame exactly.
    - other_frame_type: a CRC-valid type 0x02 frame at offset (52 bytes), no seq.
    - invalid_status: count frames from offset with one valid bit cleared ("status" key).
    - bad_value: the frame at offset has a NaN increment, valid CRC ("field" key).
    - bit_failed: count frames from offset with status bit 8 (built-in test failed) set.
    - resync: count junk bytes at offset between two frames; seq_first is the next frame's.
    - truncated: the last frame cut to count bytes at offset ("count" = bytes kept).
    """
    spec = faults or FaultSpec()
    n = len(record)
    rng = np.random.default_rng(spec.seed)
    frames = record_to_frames(record)
    seq = np.asarray(record.sequence, dtype=np.int64)
    events = place_events(spec, n, rng)
    extra = mark_frames(frames, events, rng)
    fill_crc(frames)
    raw = bytearray(frames.tobytes())
    flip_bytes(raw, events, rng)
    return assemble(raw, seq, events, extra, spec, rng)


def write_bin(record: ImuRecord, path: Path, faults: FaultSpec | None = None) -> list[dict]:
    """Write ``record`` as a binary dump (docs/formats.md §1) atomically; return the faults.

    See :func:`encode_bin` for the fault entries.
    """
    data, report = encode_bin(record, faults)
    with atomic_output(Path(path)) as tmp:
        tmp.write_bytes(data)
    return report


#: Printed decimals of the text export. Rounding error std is q/sqrt(12) for a step q: gyro
#: 1e-10 deg/s (1.7e-12 rad/s; ~2e-8 of the default 1.7e-3 deg/s per-sample noise), accel
#: 1e-8 m/s^2 (~6e-7 of the default 5e-3 m/s^2 per-sample noise), time 1 us, temperature 1e-3
#: deg C: all far below 1 % of the white noise, and a noise-free record keeps ~1e-12 rad/s.
CSV_DECIMALS = {"time_s": 6, "gyro": 10, "acc": 8, "temp_c": 3}


def csv_metadata(cfg: SimConfig) -> dict[str, object]:
    """The `#` header of a text export for a simulated unit (docs/formats.md §2)."""
    return {
        "unit": cfg.unit,
        "serial": cfg.serial,
        "rate_hz": f"{cfg.rate_hz:g}",
        "latitude_deg": repr(float(cfg.latitude_deg)),
        "longitude_deg": repr(float(cfg.longitude_deg)),
        "height_m": repr(float(cfg.height_m)),
        "heading_deg": repr(float(cfg.heading_deg)),
        "start_utc": cfg.start_utc,
    }


def encode_csv(record: ImuRecord, metadata: dict[str, object], sep: str = ";",
               decimal: str = ",") -> str:
    """Text export of ``record``: `# key: value` lines, header row, one line of mean rates a sample.

    Gyro deg/s, accel m/s^2 (specific force), temperature deg C, time_s end of interval;
    decimals as in :data:`CSV_DECIMALS`. Extra columns of the record follow the standard ones.
    """
    if sep not in (";", ",") or decimal not in (".", ","):
        raise PipelineError(f"text export: sep={sep!r} decimal={decimal!r}: expected sep ';' or "
                            "',' and decimal '.' or ','")
    if sep == decimal:
        raise PipelineError(f"text export: sep and decimal are both {sep!r}: expected "
                            "decimal '.' with sep ','")
    d = CSV_DECIMALS
    gyro_dps = np.degrees(record.gyro_rate_radps)
    acc = record.specific_force_mps2
    columns = [np.asarray(record.time_s, float), *gyro_dps.T, *acc.T,
               np.asarray(record.temperature_c, float), *record.extra.values()]
    fmts = ([f"%.{d['time_s']}f"] + [f"%.{d['gyro']}f"] * 3 + [f"%.{d['acc']}f"] * 3
            + [f"%.{d['temp_c']}f"] + ["%.17g"] * len(record.extra))
    fmt = sep.join(fmts)
    table = np.column_stack(columns) if len(record) else np.empty((0, len(fmts)))
    body = "\n".join(fmt % tuple(row) for row in table.tolist())
    if decimal != ".":
        body = body.replace(".", decimal)
    lines = [f"# {k}: {v}" for k, v in metadata.items()]
    lines.append(sep.join([*TEXT_COLUMNS, *record.extra.keys()]))
    return "\n".join(lines) + "\n" + body + ("\n" if body else "")


def write_csv(record: ImuRecord, path: Path, metadata: dict[str, object], sep: str = ";",
              decimal: str = ",") -> None:
    """Write the text export of ``record`` (see :func:`encode_csv`) atomically, UTF-8."""
    text = encode_csv(record, metadata, sep=sep, decimal=decimal)
    with atomic_output(Path(path)) as tmp:
        tmp.write_text(text, encoding="utf-8")

