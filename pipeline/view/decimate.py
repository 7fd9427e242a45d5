"""How many points of a long series the recording holds, and the reduction made as it is read.

The navigation series come at 10 Hz and the running estimates at 1 Hz whatever the IMU rate,
so an 8 h record holds 288,000 navigation samples per series, about 6 times more points than
a plot has pixels across, and every point costs the ``.rrd`` about 8 B per value plus 8 B of
time (about half of a long record's recording was the navigation series' values;
benchmarks/README.md). A series of more than :data:`SHOWN_POINTS_MAX` points is shown
reduced, as the raw ``/imu/data`` rates are (:mod:`pipeline.view.envelope`):

* the navigation series (velocity and attitude errors, control rates) and the temperature as
  means over blocks of ``block`` samples, each stamped at its block's last sample, with the
  min and max of each block beside them on ``<entity>/envelope``, so a short excursion stays
  visible at any zoom;
* the computed attitude of the 3D view and the running estimates (smooth: a fit over a
  growing window) as every ``block``-th sample itself, at the same stamps.

Shorter series, the paper's 4250 s record among them, go to the recording sample for sample.

The block of a series follows from its message count (the archive's summary), so the series
is reduced as it is read, chunk by chunk (:class:`BlockReducer`, :class:`RowPicker`): memory
is one chunk plus the at most :data:`SHOWN_POINTS_MAX` shown points, whatever the record's
length. The result equals :func:`reduce_series` / :func:`picked_rows` of the whole series
bit for bit (each block is reduced by the same arithmetic whichever chunk it falls in).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Points per series the recording holds at most: a record of up to 5000 s (the paper's 4250 s
#: among them) shows its 10 Hz navigation sample for sample, an 8 h one one point per 0.6 s.
SHOWN_POINTS_MAX = 50_000

#: Shown points of ``/imu/data`` per series at most (each a mean and its min/max envelope,
#: about 150 B in the viewer's memory for the six series): 10 Hz up to 11.1 h, so the 8 h
#: record is shown at the rate asked for; a longer one at the fewer points per second that
#: fit, so the view's memory and the ``.rrd`` stop growing with the record (a week at 10 Hz
#: would be 6 M points, about 0.9 GB).
RAW_POINTS_MAX = 400_000

#: Blocks of up to this many samples are reduced by one numpy operation per sample of the
#: block over all blocks at once (about 4x faster than ``mean/min/max(axis=1)`` of a
#: (K, block, 3) array, whose inner loops run over the 3 columns: 3.1 against 12.5 ms per
#: 65,536 samples of 3 columns at blocks of 40, 8 h of /imu/data at 400 Hz shown at 10 Hz);
#: longer blocks make that many calls that numpy's own reduction is as fast (measured: equal
#: at about 1000).
LOOP_BLOCK_MAX = 256


def shown_block(n: int, max_points: int = SHOWN_POINTS_MAX) -> int:
    """Samples per shown point for a series of ``n`` samples (1: every sample)."""
    return max(1, math.ceil(n / max_points))


def picked_rows(n: int, block: int) -> np.ndarray:
    """Indices of the last sample of each whole block of ``block`` (an incomplete last block
    is dropped, as for the block means)."""
    return np.arange(block - 1, n // block * block, block, dtype=np.int64)


@dataclass
class Reduced:
    """A series reduced over blocks of ``block`` samples: stamp of each block's last sample
    [ns] (K,), and the mean, min and max of each value column (K, k). With ``block`` 1 the
    series itself (``mean``, ``low`` and ``high`` its values)."""

    block: int
    time_ns: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray

    def __len__(self) -> int:
        return len(self.time_ns)


def block_stats(values: np.ndarray, block: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, min, max) (K, k) of (K * block, k) ``values`` over consecutive blocks.

    The means are numpy's ``mean(axis=1)`` of the (K, block, k) blocks bit for bit: for
    k >= 2 numpy sums a block's samples in order, as the loop here does (checked for blocks
    of 1 to 69 and k of 2 to 4); for one column numpy sums pairwise, so numpy's mean is used.
    Min and max propagate NaN as numpy's do.
    """
    vals = np.asarray(values, dtype=np.float64)
    k = vals.shape[1] if vals.ndim == 2 else 1
    blocks = vals.reshape(-1, block, k)
    if block == 1:
        row = blocks[:, 0].copy()
        return row, row, row
    if block > LOOP_BLOCK_MAX or k == 1:
        return blocks.mean(axis=1), blocks.min(axis=1), blocks.max(axis=1)
    total = blocks[:, 0].copy()
    low = total.copy()
    high = total.copy()
    for j in range(1, block):
        col = blocks[:, j]
        total += col
        np.minimum(low, col, out=low)
        np.maximum(high, col, out=high)
    total /= block
    return total, low, high


def reduce_series(time_ns: np.ndarray, values: np.ndarray, block: int) -> Reduced:
    """Means and min/max envelopes of (N, k) ``values`` over consecutive blocks of ``block``
    samples (an incomplete last block is dropped)."""
    vals = np.asarray(values, dtype=np.float64).reshape(len(time_ns), -1)
    rows = picked_rows(len(time_ns), block)
    mean, low, high = block_stats(vals[: rows.size * block], block)
    return Reduced(block, np.asarray(time_ns, dtype=np.int64)[rows], mean, low, high)


class BlockReducer:
    """:func:`reduce_series` of one or more (N, k) series sharing their sample times, fed
    chunk by chunk in time order (:meth:`add`); :meth:`result` gives one :class:`Reduced`
    per series. The samples of a block that straddles two chunks wait in a carry."""

    def __init__(self, block: int, n_series: int = 1) -> None:
        self.block = int(block)
        self.count = 0
        self._carry_t = np.zeros(0, dtype=np.int64)
        self._carry: list[np.ndarray] | None = None
        self._times: list[np.ndarray] = []
        self._parts: list[list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = [
            [] for _ in range(n_series)]

    def add(self, time_ns: np.ndarray, *values: np.ndarray) -> None:
        """The next samples: times (n,) [ns] and each series' (n, k) values."""
        t = np.asarray(time_ns, dtype=np.int64)
        vals = [np.asarray(v, dtype=np.float64).reshape(len(t), -1) for v in values]
        if len(vals) != len(self._parts):
            raise ValueError(f"expected {len(self._parts)} series, got {len(vals)}")
        self.count += len(t)
        block = self.block
        if self._carry is not None and len(self._carry_t):
            need = block - len(self._carry_t)
            t_head = np.concatenate([self._carry_t, t[:need]])
            v_head = [np.concatenate([c, v[:need]]) for c, v in zip(self._carry, vals,
                                                                      strict=True)]
            t, vals = t[need:], [v[need:] for v in vals]
            if len(t_head) < block:
                self._carry_t, self._carry = t_head, v_head
                return
            self._take(t_head, v_head)
        whole = len(t) // block * block
        if whole:
            self._take(t[:whole], [v[:whole] for v in vals])
        self._carry_t = t[whole:].copy()
        self._carry = [v[whole:].copy() for v in vals]

    def _take(self, t: np.ndarray, vals: list[np.ndarray]) -> None:
        self._times.append(t[self.block - 1 :: self.block].copy())
        for parts, v in zip(self._parts, vals, strict=True):
            parts.append(block_stats(v, self.block))

    def result(self) -> list[Reduced]:
        """The whole blocks so far, one :class:`Reduced` per series (an incomplete last
        block is dropped)."""
        time_ns = (np.concatenate(self._times) if self._times
                   else np.zeros(0, dtype=np.int64))
        out = []
        for i, parts in enumerate(self._parts):
            if parts:
                mean, low, high = (np.concatenate([p[j] for p in parts]) for j in range(3))
            else:
                width = self._carry[i].shape[1] if self._carry is not None else 1
                mean = low = high = np.zeros((0, width))
            out.append(Reduced(self.block, time_ns, mean, low, high))
        return out


class RowPicker:
    """:func:`picked_rows` of a series fed chunk by chunk: the last sample of each whole
    block of ``block``, of the times and of every column array given to :meth:`add`."""

    def __init__(self, block: int, n_columns: int = 1) -> None:
        self.block = int(block)
        self.count = 0
        self._times: list[np.ndarray] = []
        self._cols: list[list[np.ndarray]] = [[] for _ in range(n_columns)]

    def add(self, time_ns: np.ndarray, *columns: np.ndarray) -> None:
        """The next samples: times (n,) [ns] and each column array (n, ...)."""
        t = np.asarray(time_ns, dtype=np.int64)
        first = (self.block - 1 - self.count) % self.block  # first row ending a block
        self.count += len(t)
        self._times.append(t[first :: self.block].copy())
        for store, col in zip(self._cols, columns, strict=True):
            store.append(np.asarray(col)[first :: self.block].copy())

    def result(self) -> tuple[np.ndarray, list[np.ndarray]]:
        """(times (K,) [ns], each column's picked rows)."""
        time_ns = (np.concatenate(self._times) if self._times
                   else np.zeros(0, dtype=np.int64))
        return time_ns, [np.concatenate(c) if c else np.zeros(0) for c in self._cols]
