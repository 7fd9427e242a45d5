"""The input channels of an archive, built from the samples and their ingest diagnostics.

Functions and block-by-block accumulators from model types to (log_time_ns, payloads) ready
for ``ArchiveWriter.write_messages``; topics and types as in the docs/design.md §3.1 channel table.
"""

from __future__ import annotations

import numpy as np

from pipeline.archive import codec
from pipeline.core.model import Diagnostics, Fault, ImuRecord
from pipeline.core.runlength import runs
from pipeline.core.vocabulary import ERROR_KINDS, LogLevel


def imu_messages(record: ImuRecord, log_ns: np.ndarray) -> np.ndarray:
    """sensor_msgs/msg/Imu payloads (N, size): mean rates = increment / period, body frame."""
    return codec.encode_imu(log_ns, record.gyro_rate_radps, record.specific_force_mps2)


class TemperatureMeans:
    """1 Hz means of the temperature [deg C], fed the samples block by block.

    Samples are grouped by whole seconds of record time (the first second holds samples whose
    interval ends in (0, 1] s; record time 0 is one period before the first sample's unit
    time); each mean is stamped at the last sample of its second. Seconds without a finite
    temperature give no message. Each second's sum is accumulated sample by sample in order,
    so the means are the same whatever the blocks (a second may straddle two); memory: one
    entry per second.
    """

    def __init__(self, period_s: float) -> None:
        self._period_s = period_s
        self._origin_s: float | None = None
        self._bins: dict[int, list] = {}  # second -> [sum, count, stamp of its last sample]

    def add(self, record: ImuRecord, log_ns: np.ndarray) -> None:
        """The next samples and their log times [ns]."""
        if len(record) and self._origin_s is None:
            self._origin_s = float(record.time_s[0]) - self._period_s
        temp = np.asarray(record.temperature_c, dtype=np.float64)
        finite = np.isfinite(temp)
        if not finite.any():
            return
        assert self._origin_s is not None
        sec = np.ceil(record.time_s - self._origin_s - 1e-9).astype(np.int64)
        sec = np.maximum(sec - 1, 0)
        idx, sec_f, temp_f = np.flatnonzero(finite), sec[finite], temp[finite]
        bins, inverse = np.unique(sec_f, return_inverse=True)
        sums = np.bincount(inverse, weights=temp_f)
        counts = np.bincount(inverse)
        last = np.zeros(bins.size, dtype=np.int64)
        np.maximum.at(last, inverse, idx)
        for k, b in enumerate(bins.tolist()):
            stamp = int(log_ns[last[k]])
            entry = self._bins.get(b)
            if entry is None:
                self._bins[b] = [float(sums[k]), int(counts[k]), stamp]
                continue
            total = entry[0]
            for v in temp_f[inverse == k].tolist():  # the same order of additions as one pass
                total += v
            entry[0], entry[1], entry[2] = total, entry[1] + int(counts[k]), stamp

    def messages(self) -> tuple[np.ndarray, np.ndarray]:
        """(log_time_ns (M,), payloads (M, size)), seconds in order."""
        if not self._bins:
            return np.zeros(0, np.int64), np.zeros((0, 0), np.uint8)
        keys = sorted(self._bins)
        sums = np.array([self._bins[k][0] for k in keys], dtype=np.float64)
        counts = np.array([self._bins[k][1] for k in keys], dtype=np.int64)
        stamps = np.array([self._bins[k][2] for k in keys], dtype=np.int64)
        return stamps, codec.encode_temperature(stamps, sums / counts)


class StatusSpans:
    """One sins_calib/msg/ImuStatus per span of constant status, stamped at its first
    sample, fed the samples block by block (a span may continue across blocks)."""

    def __init__(self) -> None:
        self._spans: list[list[int]] = []  # [stamp, status, seq first, seq last, count]

    def add(self, record: ImuRecord, log_ns: np.ndarray) -> None:
        """The next samples and their log times [ns]."""
        status = np.asarray(record.status)
        if status.size == 0:
            return
        starts, ends = runs(status)
        seq = record.sequence
        for k, (a, b) in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
            word = int(status[a])
            if k == 0 and self._spans and self._spans[-1][1] == word:
                self._spans[-1][3] = int(seq[b])
                self._spans[-1][4] += b - a + 1
            else:
                self._spans.append([int(log_ns[a]), word, int(seq[a]), int(seq[b]), b - a + 1])

    def messages(self) -> tuple[np.ndarray, np.ndarray]:
        """(log_time_ns (M,), payloads (M, size)); sequence numbers go out as u32."""
        if not self._spans:
            return np.zeros(0, np.int64), np.zeros((0, 0), np.uint8)
        cols = np.array(self._spans, dtype=np.int64)
        stamps = cols[:, 0]
        return stamps, codec.encode_imu_status(stamps, cols[:, 1].astype(np.uint16), cols[:, 2],
                                               cols[:, 3], cols[:, 4])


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
    diag: Diagnostics, stamps_ns: np.ndarray, file_name: str
) -> tuple[np.ndarray, list[bytes]]:
    """One rcl_interfaces/msg/Log per fault, stamped ``stamps_ns[k]`` (the log time of the
    sample :func:`fault_sample_index` names): name "ingest", function = fault kind, file = the
    dump's name, line = text line (0 for binary), msg = the fault's message (which names byte
    offset and sequence numbers), level ERROR or WARN."""
    stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(len(diag.faults))
    payloads: list[bytes] = []
    for k, f in enumerate(diag.faults):
        stamp = int(stamps[k])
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
