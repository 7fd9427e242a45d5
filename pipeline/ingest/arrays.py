"""Stamped sample arrays as an ingest source: the common part of PX4 logs, MAT files and text
with a column map (and of ROS bags' unit and temperature handling).

A reader hands over :class:`StampedArrays`: the stamps [ns] in stored order, gyro and
accelerometer values in the source's axes as rates or increments in named units
(:data:`GYRO_UNITS`, :data:`ACCEL_UNITS`) and, optionally, a temperature [deg C].
:class:`ArraySamples` turns them into a :class:`pipeline.ingest.dump.DumpSamples`: rows with a
value that is not finite are dropped (a ``bad_value`` finding), the stamps are examined
(:func:`pipeline.ingest.timestamps.examine_stamps`: out of order sorted and said, duplicates,
gaps, jitter, rate changes, the robust period), rates become increments over that period
(``dtheta = omega * dt``, ``dv = f * dt``), increments are converted to rad and m/s, and every
vector goes through the source's axis map into the project's RFU (:mod:`pipeline.ingest.frames`).
The samples are yielded block by block.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.core.errors import DumpFormatError, PipelineError
from pipeline.core.model import Diagnostics, Fault, ImuRecord
from pipeline.core.session import Session
from pipeline.core.units import RAD_PER_ARCSEC, RAD_PER_DEG, S_PER_H, STANDARD_GRAVITY_MPS2
from pipeline.core.vocabulary import STATUS_ALL_VALID, DumpForm, FaultKind
from pipeline.ingest.frames import AxisMap
from pipeline.ingest.timestamps import NS_PER_S, TimedSamples, TimeFindings, examine_stamps

#: Samples per block of :meth:`ArraySamples.blocks`.
BLOCK_SAMPLES = 1 << 16


@dataclass(frozen=True)
class Unit:
    """A named unit of a gyro or accelerometer column.

    Attributes:
        name: as written (``deg/s``, ``m/s^2``, ``arcsec``, ...).
        increment: True for an increment over the sample interval (rad, m/s), False for a
            rate (rad/s, m/s^2).
        to_si: factor to rad (rad/s) or m/s (m/s^2).
    """

    name: str
    increment: bool
    to_si: float

    def increments(self, values: np.ndarray, period_s: float) -> np.ndarray:
        """Increments [rad or m/s] of ``values`` in this unit over samples of ``period_s``."""
        si = values * self.to_si if self.to_si != 1.0 else values
        return si if self.increment else si * period_s


def _units(*units: Unit) -> dict[str, Unit]:
    return {u.name: u for u in units}


#: Gyro units: rates rad/s, deg/s, deg/h; increments rad, deg, arcsec.
GYRO_UNITS = _units(
    Unit("rad/s", False, 1.0), Unit("deg/s", False, RAD_PER_DEG),
    Unit("deg/h", False, RAD_PER_DEG / S_PER_H),
    Unit("rad", True, 1.0), Unit("deg", True, RAD_PER_DEG), Unit("arcsec", True, RAD_PER_ARCSEC))
#: Accelerometer units: rates m/s^2, g (standard gravity); increments m/s.
ACCEL_UNITS = _units(
    Unit("m/s^2", False, 1.0), Unit("g", False, STANDARD_GRAVITY_MPS2), Unit("m/s", True, 1.0))
#: Time units of a time column, in ns each.
TIME_UNITS_NS: dict[str, int] = {"s": NS_PER_S, "ms": 1_000_000, "us": 1_000, "ns": 1}


def unit_named(table: dict[str, Unit], name: str, what: str) -> Unit:
    """The unit ``name`` of ``table``.

    Raises:
        PipelineError: an unknown name (the message lists the known ones).
    """
    try:
        return table[name]
    except KeyError:
        raise PipelineError(f"{what} {name!r}: expected one of {', '.join(table)}") from None


def source_sha256(path: Path) -> str:
    """sha256 of a file; of a folder, that of its files' names and sha256 in name order."""
    if path.is_file():
        with open(path, "rb") as fh:
            return hashlib.file_digest(fh, "sha256").hexdigest()
    digest = hashlib.sha256()
    for p in sorted(q for q in path.iterdir() if q.is_file()):
        digest.update(f"{p.name}\0{source_sha256(p)}\n".encode())
    return digest.hexdigest()


def latest_at(series_ns: np.ndarray, values: np.ndarray, stamps_ns: np.ndarray) -> np.ndarray:
    """The value of the series (increasing stamps ``series_ns``) at or before each stamp,
    NaN before its first (a temperature topic sampled slower than the IMU)."""
    if not series_ns.size:
        return np.full(stamps_ns.size, np.nan)
    i = np.searchsorted(series_ns, stamps_ns, side="right") - 1
    return np.where(i >= 0, values[np.maximum(i, 0)], np.nan)


@dataclass(frozen=True)
class StampedArrays:
    """The samples of a source as read, in stored order and the source's axes.

    Attributes:
        stamps_ns: (N,) int64 time of each sample [ns].
        gyro: (N, 3) float64 in ``gyro_unit``.
        accel: (N, 3) float64 in ``accel_unit``.
        gyro_unit: one of :data:`GYRO_UNITS`.
        accel_unit: one of :data:`ACCEL_UNITS`.
        temperature_c: (N,) float64 [deg C], or None when the source has none.
    """

    stamps_ns: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    gyro_unit: Unit
    accel_unit: Unit
    temperature_c: np.ndarray | None = None


@dataclass(frozen=True)
class SourceFacts:
    """What a source is, for the archive's ``source`` metadata record and its attachment.

    Attributes:
        form: the input's form.
        path: the input file.
        axes: its body axes and the map into RFU.
        record: further entries of the ``source`` record (``topic``, ``variable``, ...).
        attach: attach the file to the archive (``--no-attach``: only its sha256).
    """

    form: DumpForm
    path: Path
    axes: AxisMap
    record: tuple[tuple[str, str], ...] = ()
    attach: bool = True


def _finite_rows(arrays: StampedArrays, name: str
                 ) -> tuple[np.ndarray, list[tuple[int, Fault]]]:
    """Indices of the rows whose values are all finite, and a finding (with its stamp) for
    the others."""
    ok = np.isfinite(arrays.gyro).all(axis=1) & np.isfinite(arrays.accel).all(axis=1)
    bad = np.flatnonzero(~ok)
    if not bad.size:
        return np.arange(ok.size), []
    return np.flatnonzero(ok), [(int(arrays.stamps_ns[bad[0]]), Fault(
        FaultKind.BAD_VALUE, f"{bad.size} sample(s) with a value that is not finite, the first "
        f"at {int(arrays.stamps_ns[bad[0]]) / NS_PER_S:.6f} s (row {int(bad[0]) + 1} of "
        f"{name}); dropped", count=int(bad.size)))]


class ArraySamples(TimedSamples):
    """:class:`StampedArrays` as a :class:`pipeline.ingest.dump.DumpSamples`."""

    def __init__(self, arrays: StampedArrays, facts: SourceFacts, *, header: Session | None = None,
                 block_samples: int = BLOCK_SAMPLES) -> None:
        n = arrays.stamps_ns.shape[0]
        name = facts.path.name
        if arrays.gyro.shape != (n, 3) or arrays.accel.shape != (n, 3):
            raise DumpFormatError(f"{name}: expected three gyro and three accelerometer values "
                                  f"a sample, got {arrays.gyro.shape} and {arrays.accel.shape}")
        self.form = facts.form
        self.facts = facts
        self.axes = facts.axes
        self.header = header or Session()
        self.sha256 = source_sha256(facts.path)
        self._arrays = arrays
        self._block = block_samples
        self._rows_read = n
        finite, bad = _finite_rows(arrays, name)
        try:
            # (indexing made a copy of the stamps: it may be sorted in place)
            found = examine_stamps(arrays.stamps_ns[finite], name=name, overwrite_input=True)
        except ValueError as exc:
            raise DumpFormatError(str(exc)) from None
        self._index = finite if found.order is None else finite[found.order]
        if bad:
            faults = sorted([*zip(found.fault_stamps_ns.tolist(), found.faults, strict=True),
                             *bad], key=lambda x: x[0])
            found = TimeFindings(
                period_s=found.period_s, stamps_ns=found.stamps_ns, order=found.order,
                sequence=found.sequence, faults=[f for _, f in faults],
                fault_stamps_ns=np.array([t for t, _ in faults], dtype=np.int64),
                duplicates_dropped=found.duplicates_dropped, gaps=found.gaps,
                samples_missing=found.samples_missing)
        self.findings: TimeFindings = found

    @property
    def timing(self) -> TimeFindings:
        return self.findings

    def blocks(self) -> Iterator[ImuRecord]:
        a_ = self._arrays
        f = self.findings
        period = self.period_s
        for a in range(0, self.n_samples, self._block):
            idx = self._index[a:a + self._block]
            m = idx.size
            temperature = (a_.temperature_c[idx] if a_.temperature_c is not None
                           else np.full(m, np.nan))
            yield ImuRecord(
                time_s=f.stamps_ns[a:a + m] / NS_PER_S,
                dtheta_rad=self.axes.to_rfu(a_.gyro_unit.increments(a_.gyro[idx], period)),
                dv_mps=self.axes.to_rfu(a_.accel_unit.increments(a_.accel[idx], period)),
                period_s=period,
                temperature_c=np.asarray(temperature, dtype=np.float64),
                status=np.full(m, STATUS_ALL_VALID, dtype=np.uint16),
                sequence=f.sequence[a:a + m],
            )

    def diagnostics(self) -> Diagnostics:
        return self.findings.diagnostics(self._rows_read)

    def fault_times_s(self) -> np.ndarray:
        return self.findings.fault_stamps_ns / NS_PER_S

    def source_record(self) -> dict[str, str]:
        """The ``source`` metadata record: format, name, the reader's entries, frame, map,
        sha256, whether the file is attached, the units read."""
        a, fa = self._arrays, self.facts
        return {
            "format": str(self.form),
            "name": fa.path.name,
            **dict(fa.record),
            "frame": self.axes.frame,
            "axes": self.axes.axes,
            "gyro_unit": a.gyro_unit.name,
            "accel_unit": a.accel_unit.name,
            "sha256": self.sha256,
            "attached": "true" if fa.attach else "false",
        }

    def attachments(self) -> list[tuple[str, Path]]:
        """(name, path) of the original file (none with ``--no-attach``)."""
        return [(self.facts.path.name, self.facts.path)] if self.facts.attach else []

    def close(self) -> None:
        pass
