"""The input channels of an archive, built from an ImuRecord and its ingest diagnostics.

Pure functions from model types to (log_time_ns, payloads, sequence) ready for
``ArchiveWriter.write_messages``; topics and types as in the docs/design.md §3.1 channel table.
"""

from __future__ import annotations

import numpy as np

from pipeline.archive import codec
from pipeline.model import Diagnostics, Fault, ImuRecord
from pipeline.runlength import runs
from pipeline.vocabulary import ERROR_KINDS, LogLevel


def imu_messages(record: ImuRecord, log_ns: np.ndarray) -> np.ndarray:
    """sensor_msgs/msg/Imu payloads (N, size): mean rates = increment / period, body frame."""
    return codec.encode_imu(log_ns, record.gyro_rate_radps, record.specific_force_mps2)


def temperature_messages(
    record: ImuRecord, log_ns: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """1 Hz means of the temperature [deg C]: (log_time_ns (M,), payloads (M, size)).

    Samples are grouped by whole seconds of record time (the first second holds samples whose
    interval ends in (0, 1] s); each mean is stamped at the last sample of its second. Seconds
    without a finite temperature give no message.
    """
    temp = np.asarray(record.temperature_c, dtype=np.float64)
    finite = np.isfinite(temp)
    if not finite.any():
        return np.zeros(0, np.int64), np.zeros((0, 0), np.uint8)
    sec = np.ceil(record.record_time_s - 1e-9).astype(np.int64)
    sec = np.maximum(sec - 1, 0)
    idx, sec_f, temp_f = np.flatnonzero(finite), sec[finite], temp[finite]
    bins, inverse = np.unique(sec_f, return_inverse=True)
    sums = np.bincount(inverse, weights=temp_f)
    counts = np.bincount(inverse)
    last = np.zeros(bins.size, dtype=np.int64)
    np.maximum.at(last, inverse, idx)
    stamps = log_ns[last]
    return stamps, codec.encode_temperature(stamps, sums / counts)


def status_messages(
    record: ImuRecord, log_ns: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One sins_calib/msg/ImuStatus per span of constant status, stamped at its first sample.

    Returns (log_time_ns (M,), payloads (M, size)); sequence numbers go out as u32.
    """
    status = np.asarray(record.status)
    n = status.size
    if n == 0:
        return np.zeros(0, np.int64), np.zeros((0, 0), np.uint8)
    starts, ends = runs(status)
    stamps = log_ns[starts]
    payloads = codec.encode_imu_status(
        stamps,
        status[starts],
        record.sequence[starts],
        record.sequence[ends],
        (ends - starts + 1).astype(np.int64),
    )
    return stamps, payloads


def fault_sample_index(
    fault: Fault, sequence: np.ndarray, sample_offset: np.ndarray | None
) -> int:
    """Index of the sample a fault is stamped at: the first kept sample at or after its
    sequence number, else at or after its byte offset, else the first sample."""
    n = sequence.size
    if fault.seq_first is not None:
        i = int(np.searchsorted(sequence, fault.seq_first))
    elif fault.offset is not None and sample_offset is not None:
        i = int(np.searchsorted(sample_offset, fault.offset))
    else:
        i = 0
    return min(i, n - 1)


def log_messages(
    diag: Diagnostics,
    record: ImuRecord,
    log_ns: np.ndarray,
    file_name: str,
    sample_offset: np.ndarray | None = None,
) -> tuple[np.ndarray, list[bytes]]:
    """One rcl_interfaces/msg/Log per fault: name "ingest", function = fault kind, file = the
    dump's name, line = text line (0 for binary), msg = the fault's message (which names byte
    offset and sequence numbers), level ERROR or WARN."""
    stamps = np.zeros(len(diag.faults), dtype=np.int64)
    payloads: list[bytes] = []
    for k, f in enumerate(diag.faults):
        stamp = int(log_ns[fault_sample_index(f, record.sequence, sample_offset)])
        stamps[k] = stamp
        extra = []
        if f.seq_first is not None and f"{f.seq_first}" not in f.message:
            extra.append(f"sequence {f.seq_first}..{f.seq_last}")
        msg = f.message + (f" [{'; '.join(extra)}]" if extra else "")
        payloads.append(codec.encode_log(
            stamp,
            level=LogLevel.ERROR if f.kind in ERROR_KINDS else LogLevel.WARN,
            name="ingest",
            msg=msg,
            file=file_name,
            function=f.kind,
            line=int(f.line or 0),
        ))
    return stamps, payloads
