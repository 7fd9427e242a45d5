"""How many points of a long series the recording holds: a budget per series.

The navigation series come at 10 Hz and the running estimates at 1 Hz whatever the IMU rate,
so an 8 h record holds 288,000 navigation samples per series, about 6 times more points than
a plot has pixels across, and every point costs the ``.rrd`` about 8 B per value plus 8 B of
time (the 8 h record at 400 Hz made a 117.7 MB recording, about half of its values those of
the navigation series). A series of more than :data:`SHOWN_POINTS_MAX` points is shown
reduced, as the raw ``/imu/data`` rates are (:mod:`pipeline.view.envelope`):

* the navigation series (velocity and attitude errors, control rates) as means over blocks of
  ``block`` samples, each stamped at its block's last sample, with the min and max of each
  block beside them on ``<entity>/envelope``, so a short excursion stays visible at any zoom;
* the computed attitude of the 3D view and the running estimates (smooth: a fit over a
  growing window) as every ``block``-th sample itself, at the same stamps.

Shorter series, the paper's 4250 s record among them, go to the recording sample for sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Points per series the recording holds at most: a record of up to 5000 s (the paper's 4250 s
#: among them) shows its 10 Hz navigation sample for sample, an 8 h one one point per 0.6 s.
SHOWN_POINTS_MAX = 50_000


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
    [ns] (K,), and the mean, min and max of each value column (K, k)."""

    block: int
    time_ns: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray


def reduce_series(time_ns: np.ndarray, values: np.ndarray, block: int) -> Reduced:
    """Means and min/max envelopes of (N, k) ``values`` over consecutive blocks of ``block``
    samples (an incomplete last block is dropped)."""
    vals = np.asarray(values, dtype=np.float64).reshape(len(time_ns), -1)
    rows = picked_rows(len(time_ns), block)
    whole = vals[: rows.size * block].reshape(rows.size, block, -1)
    return Reduced(block, np.asarray(time_ns, dtype=np.int64)[rows], whole.mean(axis=1),
                   whole.min(axis=1), whole.max(axis=1))
