"""Block reduction of ``/imu/data`` as it is read: means and min/max envelopes per block.

The viewer shows the raw rates at a display rate (``--raw-rate``, 10 Hz by default): each shown
point is the mean of a block of samples, and the smallest and largest sample of the block
(the envelope) go beside it, so a one-sample spike stays visible at any zoom although the
recording holds one point per block. The archive is read chunk by chunk
(:meth:`pipeline.archive.reader.ArchiveReader.iter_imu`): memory is one chunk plus the
reduced series, whatever the record's length. Means are those of
:func:`pipeline.view.timeseries.block_means` bit for bit (the same reduction over each whole
block); an incomplete last block is dropped as there.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np


@dataclass
class ImuEnvelope:
    """Per block of ``block`` samples: record time of its last sample [ns] (K,), and the mean,
    minimum and maximum (K, 3) of the gyro rates [rad/s] and specific force [m/s^2], body X,
    Y, Z. ``n_samples``: samples read; ``end_ns``: record time of the last one [ns]."""

    block: int
    time_ns: np.ndarray
    gyro_mean: np.ndarray
    gyro_min: np.ndarray
    gyro_max: np.ndarray
    accel_mean: np.ndarray
    accel_min: np.ndarray
    accel_max: np.ndarray
    n_samples: int
    end_ns: int


def reduce_imu(blocks: Iterable[dict[str, np.ndarray]], t0_ns: int, block: int) -> ImuEnvelope:
    """Reduce ``/imu/data`` blocks (columns of ``iter_imu``) to an :class:`ImuEnvelope`;
    record time = log time - ``t0_ns``."""
    keys = ("log_time_ns", "angular_velocity_radps", "linear_acceleration_mps2")
    carry: dict[str, np.ndarray] | None = None
    parts: dict[str, list[np.ndarray]] = {k: [] for k in
                                          ("t", "gm", "gn", "gx", "am", "an", "ax")}
    n_samples, end_ns = 0, 0
    for cols in blocks:
        cur = {k: cols[k] for k in keys}
        n_samples += len(cur["log_time_ns"])
        if len(cur["log_time_ns"]):
            end_ns = int(cur["log_time_ns"][-1]) - t0_ns
        if carry is not None:
            cur = {k: np.concatenate([carry[k], cur[k]]) for k in keys}
        whole = len(cur["log_time_ns"]) // block * block
        carry = {k: v[whole:] for k, v in cur.items()}
        if whole == 0:
            continue
        t = cur["log_time_ns"][block - 1:whole:block] - np.int64(t0_ns)
        g = cur["angular_velocity_radps"][:whole].reshape(-1, block, 3)
        a = cur["linear_acceleration_mps2"][:whole].reshape(-1, block, 3)
        parts["t"].append(t)
        for name, arr in (("g", g), ("a", a)):
            parts[name + "m"].append(arr.mean(axis=1) if block > 1 else arr[:, 0].copy())
            parts[name + "n"].append(arr.min(axis=1))
            parts[name + "x"].append(arr.max(axis=1))

    def cat(name: str, width: int) -> np.ndarray:
        if not parts[name]:
            return np.zeros((0, width)) if width else np.zeros(0, np.int64)
        return np.concatenate(parts[name])

    return ImuEnvelope(block=block, time_ns=cat("t", 0), gyro_mean=cat("gm", 3),
                       gyro_min=cat("gn", 3), gyro_max=cat("gx", 3), accel_mean=cat("am", 3),
                       accel_min=cat("an", 3), accel_max=cat("ax", 3), n_samples=n_samples,
                       end_ns=end_ns)
