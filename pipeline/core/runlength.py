"""Runs of equal consecutive values: the one run-length helper of the project.

Spans of a constant status word, runs of True in a mask (``values`` a bool array, keep the runs
whose value is True) and runs of consecutive integers (``values - arange``: constant exactly
where each value is one more than the one before) are all this one function. Pure numpy, so
the science core :mod:`pipeline.nav` uses it too.
"""

from __future__ import annotations

import numpy as np


def runs(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first, last): int64 index bounds, both inclusive, of each run of equal consecutive
    values of the 1-D ``values``, in order (empty arrays for an empty ``values``)."""
    v = np.asarray(values)
    if v.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    first = np.flatnonzero(np.concatenate([[True], v[1:] != v[:-1]])).astype(np.int64)
    last = np.concatenate([first[1:], [v.size]]).astype(np.int64) - 1
    return first, last
