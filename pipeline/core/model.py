"""The in-memory record passed between stages: samples and ingest diagnostics (the session facts:
:mod:`pipeline.core.session`).

Frames, units and time as in the package docstring (:mod:`pipeline`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pipeline.core.vocabulary import FaultKind


@dataclass
class ImuRecord:
    """Samples of one recording, as increments over each sample interval.

    Attributes:
        time_s: (N,) float64, end of each sample interval, seconds of unit time.
        dtheta_rad: (N, 3) float64, gyro angle increments, body X, Y, Z [rad].
        dv_mps: (N, 3) float64, velocity increments (specific force integrated), body [m/s].
        period_s: nominal sample interval [s] (1 / rate_hz); every increment spans one period.
        temperature_c: (N,) float64 sensor-block temperature [deg C], NaN where not recorded.
        status: (N,) uint16 status word of the unit (bits:
            :class:`pipeline.core.vocabulary.Status`).
        sequence: (N,) int64 unit sequence counter, unwrapped past 2^32 (text forms: 0..N-1
            adjusted for gaps in time).
        extra: other columns of a text export, kept by name, each (N,).
    """

    time_s: np.ndarray
    dtheta_rad: np.ndarray
    dv_mps: np.ndarray
    period_s: float
    temperature_c: np.ndarray
    status: np.ndarray
    sequence: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.time_s)
        for name in ("dtheta_rad", "dv_mps"):
            arr = getattr(self, name)
            if arr.shape != (n, 3):
                raise ValueError(f"ImuRecord.{name}: expected shape ({n}, 3), got {arr.shape}")
        for name in ("temperature_c", "status", "sequence"):
            arr = getattr(self, name)
            if arr.shape != (n,):
                raise ValueError(f"ImuRecord.{name}: expected shape ({n},), got {arr.shape}")

    def __len__(self) -> int:
        return len(self.time_s)

    @classmethod
    def concat(cls, parts: Sequence[ImuRecord], period_s: float) -> ImuRecord:
        """The records ``parts`` (at least one; the blocks of one dump, in order) joined sample
        after sample at ``period_s``; the extra columns are those of the first part."""
        def join(name: str) -> np.ndarray:
            return np.concatenate([getattr(p, name) for p in parts])

        return cls(
            time_s=join("time_s"),
            dtheta_rad=join("dtheta_rad"),
            dv_mps=join("dv_mps"),
            period_s=period_s,
            temperature_c=join("temperature_c"),
            status=join("status"),
            sequence=join("sequence"),
            extra={k: np.concatenate([p.extra[k] for p in parts]) for k in parts[0].extra},
        )

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.period_s

    @property
    def gyro_rate_radps(self) -> np.ndarray:
        """(N, 3) mean angular rate over each interval, body [rad/s]."""
        return self.dtheta_rad / self.period_s

    @property
    def specific_force_mps2(self) -> np.ndarray:
        """(N, 3) mean specific force over each interval, body [m/s^2]."""
        return self.dv_mps / self.period_s

    @property
    def record_time_s(self) -> np.ndarray:
        """(N,) seconds of record time: 0 at the start of the first interval."""
        if len(self.time_s) == 0:
            return self.time_s.copy()
        return self.time_s - (self.time_s[0] - self.period_s)

    def slice(self, index: slice | np.ndarray) -> ImuRecord:
        """A new record holding the samples selected by ``index`` (a slice or a mask)."""
        return ImuRecord(
            time_s=self.time_s[index],
            dtheta_rad=self.dtheta_rad[index],
            dv_mps=self.dv_mps[index],
            period_s=self.period_s,
            temperature_c=self.temperature_c[index],
            status=self.status[index],
            sequence=self.sequence[index],
            extra={k: v[index] for k, v in self.extra.items()},
        )


@dataclass
class Fault:
    """One ingest finding.

    ``kind`` is one of :class:`pipeline.core.vocabulary.FaultKind`. ``offset`` is a byte offset
    into the dump (binary) and ``line`` a 1-based line number (text); ``seq_first``..``seq_last``
    the unit sequence numbers concerned; ``count`` how many frames or samples.
    """

    kind: FaultKind
    message: str
    offset: int | None = None
    line: int | None = None
    seq_first: int | None = None
    seq_last: int | None = None
    count: int = 1


@dataclass
class Diagnostics:
    """What ingest found in a dump: counters for the summary and every fault in order."""

    frames_read: int = 0
    frames_valid: int = 0
    frames_corrupted: int = 0
    resyncs: int = 0
    gaps: int = 0
    samples_missing: int = 0
    duplicates_dropped: int = 0
    faults: list[Fault] = field(default_factory=list)

    def count(self, kind: FaultKind) -> int:
        """Number of fault entries of one kind."""
        return sum(1 for f in self.faults if f.kind == kind)
