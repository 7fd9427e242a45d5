"""Block reduction of ``/imu/data`` as it is read: means and min/max envelopes per block.

The viewer shows the raw rates at a display rate (``--raw-rate``, 10 Hz by default): each shown
point is the mean of a block of samples, and the smallest and largest sample of the block
(the envelope) go beside it, so a one-sample spike stays visible at any zoom although the
recording holds one point per block. The archive is read chunk by chunk
(:meth:`pipeline.archive.reader.ArchiveReader.iter_imu`): memory is one chunk plus the
reduced series, whatever the record's length. Means are numpy's ``mean(axis=1)`` of each
whole block bit for bit (:func:`pipeline.view.decimate.block_stats`); an incomplete last
block is dropped.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from pipeline.view.decimate import BlockReducer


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
    #: Log time [ns] that record time counts from (``reduce_imu``'s ``t0_ns``).
    t0_ns: int = 0


class ImuReducer:
    """:func:`reduce_imu` fed block by block (:meth:`add`, e.g. as another reader's pass
    goes, ``pipeline.process.stage``'s ``imu_blocks``); :meth:`result` gives the envelope."""

    def __init__(self, t0_ns: int, block: int) -> None:
        self.t0_ns = int(t0_ns)
        self.block = int(block)
        self._reducer = BlockReducer(self.block, n_series=2)
        self._end_ns = 0

    def add(self, cols: dict[str, np.ndarray]) -> None:
        """The next block of ``/imu/data`` (columns of ``iter_imu``; not changed)."""
        t = cols["log_time_ns"]
        if len(t) == 0:
            return
        self._end_ns = int(t[-1]) - self.t0_ns
        self._reducer.add(t - np.int64(self.t0_ns), cols["angular_velocity_radps"],
                          cols["linear_acceleration_mps2"])

    def result(self) -> ImuEnvelope:
        gyro, accel = self._reducer.result()
        return ImuEnvelope(block=self.block, time_ns=gyro.time_ns, gyro_mean=gyro.mean,
                           gyro_min=gyro.low, gyro_max=gyro.high, accel_mean=accel.mean,
                           accel_min=accel.low, accel_max=accel.high,
                           n_samples=self._reducer.count, end_ns=self._end_ns,
                           t0_ns=self.t0_ns)


def reduce_imu(blocks: Iterable[dict[str, np.ndarray]], t0_ns: int, block: int) -> ImuEnvelope:
    """Reduce ``/imu/data`` blocks (columns of ``iter_imu``) to an :class:`ImuEnvelope`;
    record time = log time - ``t0_ns``."""
    reducer = ImuReducer(t0_ns, block)
    for cols in blocks:
        reducer.add(cols)
    return reducer.result()
