"""A record of body increments read in blocks: the one input protocol of the science core.

An :class:`ImuBlocks` is a stationary record of N samples at ``period_s`` [s] whose increments
dtheta [rad] and dv [m/s] (body axes, package conventions of :mod:`pipeline`) are read as
consecutive (n, 3) float64 blocks by :meth:`ImuBlocks.blocks`, as many times as a computation
needs passes over the record. Nothing here knows where the samples come from: an in-memory
pair of arrays (:class:`ArrayBlocks`, what :func:`pipeline.nav.calibration.calibrate` wraps its
arguments in) or an archive read chunk by chunk (the process stage's). Passes over a source
hold one block at a time, so a record of any length costs the memory of a block.

Blocks may have any sizes (the archive's chunks); computations whose result depends on how the
record is split (float sums) regroup them with :func:`rechunk`, so that the same record gives
the same numbers whatever the source's block size.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Protocol, runtime_checkable

import numpy as np

from pipeline.core.errors import PipelineError

#: Default block of :class:`ArrayBlocks` [samples]: one block of increments is then
#: 2 x 65,536 x 3 doubles = 3 MiB, small against the record and large enough that the per-block
#: Python overhead of a pass (a few microseconds) is negligible.
ARRAY_BLOCK = 1 << 16

Block = tuple[np.ndarray, np.ndarray]


@runtime_checkable
class ImuBlocks(Protocol):
    """A re-iterable record of increments (module docstring)."""

    @property
    def period_s(self) -> float:
        """Sample period T [s]."""
        ...

    @property
    def n_samples(self) -> int:
        """Samples in the record, N."""
        ...

    def blocks(self, start: int = 0, stop: int | None = None) -> Iterator[Block]:
        """(dtheta_rad (n, 3), dv_mps (n, 3)) float64 blocks of samples start..stop (stop None:
        N) in order; callers must not modify them."""
        ...


class ArrayBlocks:
    """An :class:`ImuBlocks` over two (N, 3) arrays in memory, ``block_samples`` per block
    (None: one block, the arrays themselves)."""

    def __init__(self, dtheta_rad: np.ndarray, dv_mps: np.ndarray, period_s: float,
                 block_samples: int | None = ARRAY_BLOCK) -> None:
        self.dtheta_rad = np.asarray(dtheta_rad, float)
        self.dv_mps = np.asarray(dv_mps, float)
        if (self.dtheta_rad.ndim != 2 or self.dtheta_rad.shape[1:] != (3,)
                or self.dv_mps.shape != self.dtheta_rad.shape):
            raise PipelineError(f"record: dtheta_rad {self.dtheta_rad.shape}, dv_mps "
                                f"{self.dv_mps.shape}: expected two (N, 3) arrays of one length")
        if block_samples is not None and block_samples < 1:
            raise PipelineError(f"record: block_samples={block_samples}: expected >= 1")
        self._period_s = float(period_s)
        self.block_samples = block_samples

    @property
    def period_s(self) -> float:
        return self._period_s

    @property
    def n_samples(self) -> int:
        return len(self.dtheta_rad)

    def blocks(self, start: int = 0, stop: int | None = None) -> Iterator[Block]:
        a, b = _bounds(start, stop, self.n_samples)
        step = (b - a) if self.block_samples is None else self.block_samples
        for i in range(a, b, max(step, 1)):
            j = min(b, i + step)
            yield self.dtheta_rad[i:j], self.dv_mps[i:j]


class WindowBlocks:
    """Samples start..stop of another source as a source of its own (sample 0 = ``start``)."""

    def __init__(self, source: ImuBlocks, start: int, stop: int | None = None) -> None:
        self.source = source
        self.start, self.stop = _bounds(start, stop, source.n_samples)

    @property
    def period_s(self) -> float:
        return self.source.period_s

    @property
    def n_samples(self) -> int:
        return self.stop - self.start

    def blocks(self, start: int = 0, stop: int | None = None) -> Iterator[Block]:
        a, b = _bounds(start, stop, self.n_samples)
        return self.source.blocks(self.start + a, self.start + b)


def _bounds(start: int, stop: int | None, n: int) -> tuple[int, int]:
    b = n if stop is None else int(stop)
    if not 0 <= start <= b <= n:
        raise PipelineError(f"record: samples {start}..{b}: expected a span inside 0..{n}")
    return int(start), b


def as_blocks(dtheta_rad: np.ndarray | ImuBlocks, dv_mps: np.ndarray | None,
              period_s: float, block_samples: int | None = ARRAY_BLOCK) -> ImuBlocks:
    """``dtheta_rad`` itself when it is a source (``dv_mps`` None), else an
    :class:`ArrayBlocks` of the two arrays."""
    if isinstance(dtheta_rad, ImuBlocks):
        if dv_mps is not None:
            raise PipelineError("record: a source and dv_mps given: expected one or the other")
        return dtheta_rad
    if dv_mps is None:
        raise PipelineError("record: dtheta_rad without dv_mps")
    return ArrayBlocks(dtheta_rad, dv_mps, period_s, block_samples)


def rechunk(blocks: Iterable[Block], size: int) -> Iterator[Block]:
    """The same samples regrouped into blocks of exactly ``size`` (the last may be shorter)."""
    pend_th: list[np.ndarray] = []
    pend_dv: list[np.ndarray] = []
    have = 0
    for dth, dv in blocks:
        at = 0
        n = len(dth)
        while at < n:
            take = min(size - have, n - at)
            if have == 0 and take == size:  # a whole block inside this one: no copy
                yield dth[at:at + take], dv[at:at + take]
            else:
                pend_th.append(dth[at:at + take])
                pend_dv.append(dv[at:at + take])
                have += take
                if have == size:
                    yield np.concatenate(pend_th), np.concatenate(pend_dv)
                    pend_th, pend_dv, have = [], [], 0
            at += take
    if have:
        yield np.concatenate(pend_th), np.concatenate(pend_dv)


def collect(source: ImuBlocks, start: int = 0, stop: int | None = None) -> Block:
    """Samples start..stop of ``source`` as two (n, 3) arrays (for short spans: alignment)."""
    parts = list(source.blocks(start, stop))
    if not parts:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]))


def quiet_range(quiet_blocks: np.ndarray | None, per_block: int, start: int,
                stop: int) -> np.ndarray | None:
    """(stop - start,) bool per sample of samples start..stop from per-block flags of
    ``per_block`` samples (samples past the last block take its flag); None when there are no
    flags (all quiet)."""
    if quiet_blocks is None:
        return None
    q = np.asarray(quiet_blocks, bool)
    if len(q) == 0:
        return np.ones(stop - start, bool)
    k = np.minimum(np.arange(start, stop) // per_block, len(q) - 1)
    return q[k]
