"""A unit's binary frame layout as data: the ``[binary]`` table of a format file
(docs/formats.md §7), and the project's own 52-byte frame as one such layout.

:class:`FrameLayout` says where each field of a frame sits, in which type and byte order, and
how its value becomes SI: the engine of :mod:`pipeline.ingest.binary` decodes any layout with
the same rules (resync, checksum errors, duplicates, gaps, time jumps). :data:`OWN_LAYOUT` is
the project's frame (:mod:`pipeline.ingest.dumpformat`); docs/formats.md writes it as a
``[binary]`` table and a test checks that the table parses to it.

Reading a table (:func:`parse_binary_table`) checks every key: a bad one is a
:class:`~pipeline.core.errors.DumpFormatError` naming the format file, the table, the key and
what was expected.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.core.errors import DumpFormatError, PipelineError
from pipeline.core.units import (
    RAD_PER_ARCSEC,
    RAD_PER_DEG,
    S_PER_H,
    STANDARD_GRAVITY_MPS2,
)
from pipeline.core.vocabulary import STATUS_ALL_VALID, STATUS_BIT_FAILED, SYNC
from pipeline.ingest import dumpformat
from pipeline.ingest.crc import CHECKSUM_BYTES
from pipeline.ingest.frames import AxisMap, parse_frame

#: Field types of a format file and their numpy kinds (bits in the name, as in i16, f32).
FIELD_TYPES = {"u8": "u1", "u16": "u2", "u32": "u4", "u64": "u8", "i8": "i1", "i16": "i2",
               "i32": "i4", "i64": "i8", "f32": "f4", "f64": "f8"}
#: Gyro units: value in rad (increments) or rad/s (rates) per unit, and whether a rate.
GYRO_UNITS: dict[str, tuple[float, bool]] = {
    "rad/s": (1.0, True), "deg/s": (RAD_PER_DEG, True), "deg/h": (RAD_PER_DEG / S_PER_H, True),
    "rad": (1.0, False), "deg": (RAD_PER_DEG, False), "arcsec": (RAD_PER_ARCSEC, False),
}
#: Accelerometer units: value in m/s (increments) or m/s^2 (rates) per unit, and whether a rate.
ACCEL_UNITS: dict[str, tuple[float, bool]] = {
    "m/s^2": (1.0, True), "g": (STANDARD_GRAVITY_MPS2, True), "m/s": (1.0, False),
}
#: Unit time units [s per unit].
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: Checksum names in messages.
CHECKSUM_NAMES = {"crc32": "CRC-32", "crc32c": "CRC-32C", "crc16-ccitt": "CRC-16/CCITT",
                  "crc16-modbus": "CRC-16/MODBUS", "xor8": "XOR-8", "sum8": "SUM-8",
                  "sum16": "SUM-16", "none": "no"}
ENDIANS = {"little": "<", "big": ">"}
#: ``status`` ``bits = "project"``: the word is the project's (docs/formats.md §1), kept as is.
PROJECT_STATUS_BITS = "project"


@dataclass(frozen=True)
class Field:
    """One number in a frame: its offset [bytes], numpy type with byte order (``<u4``) and
    the factor taking its raw value to the unit of its table."""

    offset: int
    dtype: str
    scale: float = 1.0

    @property
    def size(self) -> int:
        return np.dtype(self.dtype).itemsize

    @property
    def is_float(self) -> bool:
        return np.dtype(self.dtype).kind == "f"

    @property
    def is_integer(self) -> bool:
        return not self.is_float


@dataclass(frozen=True)
class Constant:
    """A header field that must hold ``value`` (frame type, payload version)."""

    field: Field
    value: int


@dataclass(frozen=True)
class Vector:
    """Three fields (x, y, z of the source's axes) and the factor to SI per raw unit
    (``si_per_raw``: rad or m/s for increments, rad/s or m/s^2 for rates)."""

    fields: tuple[Field, Field, Field]
    unit: str
    si_per_raw: tuple[float, float, float]
    is_rate: bool


@dataclass(frozen=True)
class Checksum:
    """The checksum ``kind`` over bytes ``start``..``end - 1``, stored at ``offset`` (``none``:
    no check)."""

    kind: str
    start: int
    end: int
    offset: int
    dtype: str

    @property
    def name(self) -> str:
        return CHECKSUM_NAMES[self.kind]


@dataclass(frozen=True)
class Status:
    """The status word and how it reads: ``valid_mask`` bits all set when the sensors are
    valid, any ``fail_mask`` bit set when the built-in test failed; ``project``: the word is
    the project's (kept as is in the archive), else it is mapped onto the project's bits."""

    field: Field
    valid_mask: int
    fail_mask: int
    project: bool


@dataclass(frozen=True)
class FrameLayout:
    """A fixed-length binary frame, as the engine of :mod:`pipeline.ingest.binary` reads it.

    Attributes:
        frame_bytes: length of a frame [bytes].
        sync: the bytes every frame starts with; empty: none (a bare array of rows, frames at
            k x ``frame_bytes`` from the start of the dump, no resynchronisation).
        checksum: what is checked over which bytes.
        counter: the sample counter (unsigned); it wraps at 2^(8 x its size). None: no
            counter (the sample numbers then come from the time field's steps against
            ``rate_hz``, or are the frames' positions without a time field).
        gyro, accel: angular and velocity increments or rates, in the source's axes.
        axes: the source's body axes and their map into the project's RFU.
        time: the unit's clock (integer ticks, or a float whose ``scale`` is seconds per raw
            unit) or None (the counter and ``rate_hz`` give time).
        tick_s: seconds a tick of ``time`` (with no time field, one counter step: 1/rate_hz;
            a float clock is read in ticks of :data:`FLOAT_TICK_S`).
        rate_hz: the nominal rate [Hz]: the period when the dump holds one frame, or every
            period without a time field.
        temperature: degrees Celsius per raw unit in ``scale``; None: not sent.
        status: the status word; None: every sample valid.
        frame_type, version: header fields that must hold their value (frames of another
            type are skipped and reported, another version too).
    """

    frame_bytes: int
    sync: bytes
    checksum: Checksum
    counter: Field | None
    gyro: Vector
    accel: Vector
    axes: AxisMap = field(compare=False)
    time: Field | None = None
    tick_s: float = 1e-6
    time_unit: str = "us"
    rate_hz: float | None = None
    temperature: Field | None = None
    status: Status | None = None
    frame_type: Constant | None = None
    version: Constant | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "_dtype", _frame_dtype(self))

    @property
    def axes_text(self) -> str:
        """The explicit axis map (``x,y,z`` for RFU); compared in place of the matrix."""
        return self.axes.axes

    @property
    def dtype(self) -> np.dtype:
        """numpy structured dtype of one frame (the described fields, by name)."""
        return getattr(self, "_dtype")  # noqa: B009 (set in __post_init__ of a frozen class)

    @property
    def counter_modulus(self) -> int:
        """Where the counter wraps; without a counter, where the sample numbers (int64) would
        be read as wrapping, i.e. never in practice."""
        return 1 << (8 * self.counter.size) if self.counter is not None else 1 << 62

    @property
    def float_time(self) -> bool:
        """The time field is a float (seconds x ``time.scale``), read in ns ticks."""
        return self.time is not None and self.time.is_float

    @property
    def sync_text(self) -> str:
        """The sync bytes in hex (``none`` for a bare array of rows)."""
        return " ".join(f"{b:02X}" for b in self.sync) if self.sync else "none"

    def expected(self) -> str:
        """What a valid frame is, for messages: sync, header values, checksum."""
        parts = [f"sync {self.sync_text}" if self.sync
                 else f"frames at multiples of {self.frame_bytes} bytes"]
        if self.frame_type is not None:
            parts.append(f"type {self.frame_type.value}")
        if self.version is not None:
            parts.append(f"version {self.version.value}")
        c = self.checksum
        if c.kind == "none":
            return ", ".join(parts)
        end = c.offset + CHECKSUM_BYTES[c.kind] - 1
        return f"{', '.join(parts)} and a matching {c.name} at bytes {c.offset}..{end}"

    def same_as(self, other: FrameLayout) -> bool:
        """Equal layouts (the axis maps compared by their text)."""
        return self == other and self.axes_text == other.axes_text


def _frame_dtype(layout: FrameLayout) -> np.dtype:
    """Named fields at their offsets; the three of a vector as one (3,) field when they are
    of one type, adjacent and in order (the usual case, read without a copy)."""
    names: list[str] = []
    formats: list[Any] = []
    offsets: list[int] = []

    def add(name: str, f: Field) -> None:
        names.append(name)
        formats.append(f.dtype)
        offsets.append(f.offset)

    if layout.counter is not None:
        add("counter", layout.counter)
    for name, vec in (("gyro", layout.gyro), ("accel", layout.accel)):
        f0 = vec.fields[0]
        if vector_is_packed(vec):
            names.append(name)
            formats.append((f0.dtype, (3,)))
            offsets.append(f0.offset)
        else:
            for k, f in enumerate(vec.fields):
                add(f"{name}{k}", f)
    for name, opt in (("time", layout.time), ("temperature", layout.temperature),
                      ("status", layout.status.field if layout.status else None),
                      ("frame_type", layout.frame_type.field if layout.frame_type else None),
                      ("version", layout.version.field if layout.version else None)):
        if opt is not None:
            add(name, opt)
    c = layout.checksum
    if c.kind != "none":
        names.append("checksum")
        formats.append(c.dtype)
        offsets.append(c.offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": layout.frame_bytes})


def vector_is_packed(vec: Vector) -> bool:
    """The three fields of one type, adjacent and in order (one (3,) field of the dtype)."""
    f0 = vec.fields[0]
    return all(f.dtype == f0.dtype and f.offset == f0.offset + k * f0.size
               for k, f in enumerate(vec.fields))


def vector_raw(frames: np.ndarray, name: str, packed: bool) -> np.ndarray:
    """(N, 3) raw values of the vector ``name`` (``gyro``, ``accel``) of ``frames``."""
    if packed:
        return frames[name]
    return np.stack([frames[f"{name}{k}"] for k in range(3)], axis=1)


def vector_finite(frames: np.ndarray, layout: FrameLayout) -> np.ndarray:
    """(N,) bool: gyro and accel values of each frame all finite (integers always are), and
    its time too when that is a float."""
    ok = np.ones(frames.shape[0], dtype=bool)
    for name, vec in (("gyro", layout.gyro), ("accel", layout.accel)):
        if any(f.is_float for f in vec.fields):
            ok &= np.isfinite(vector_raw(frames, name, vector_is_packed(vec))).all(axis=1)
    if layout.float_time:
        ok &= np.isfinite(frames["time"])
    return ok


#: Tick of a float time field [s]: its seconds are read as whole nanoseconds for the checks
#: of the steps (the record keeps the float's own value).
FLOAT_TICK_S = 1e-9
#: Largest float time read [ticks]: beyond it (or not finite) a value is clipped, so that no
#: float time overflows int64 (such a frame is a ``bad_value`` or a ``time_jump``).
_FLOAT_TICKS_MAX = float(1 << 62)


def float_time_ticks(frames: np.ndarray, layout: FrameLayout) -> np.ndarray:
    """(N,) int64 float time of ``frames`` in whole ns (non-finite: 0)."""
    assert layout.time is not None
    ns = frames["time"].astype(np.float64) * (layout.time.scale / FLOAT_TICK_S)
    ns = np.nan_to_num(ns, nan=0.0, posinf=0.0, neginf=0.0)
    return np.rint(np.clip(ns, -_FLOAT_TICKS_MAX, _FLOAT_TICKS_MAX)).astype(np.int64)


def vector_si(frames: np.ndarray, name: str, vec: Vector, axes: AxisMap,
              period_s: float) -> np.ndarray:
    """(N, 3) float64 increments in the project's RFU [rad or m/s] of the vector ``name``:
    raw x its factor (x the period for rates), mapped from the source's axes."""
    v = vector_raw(frames, name, vector_is_packed(vec)).astype(np.float64)
    factor = np.asarray(vec.si_per_raw) * (period_s if vec.is_rate else 1.0)
    if not np.all(factor == 1.0):
        v *= factor
    if axes.axes != "x,y,z":
        v = axes.to_rfu(v)
    return v


# --- the project's frame ------------------------------------------------------------------


def _own_layout() -> FrameLayout:
    fields = dumpformat.FRAME_DTYPE.fields
    assert fields is not None
    off = {name: spec[1] for name, spec in fields.items()}

    def vec(name: str, unit: str) -> Vector:
        return Vector(tuple(Field(off[name] + 4 * k, "<f4") for k in range(3)),  # type: ignore[arg-type]
                      unit, (1.0, 1.0, 1.0), False)

    return FrameLayout(
        frame_bytes=dumpformat.FRAME_SIZE,
        sync=SYNC,
        checksum=Checksum("crc32", 0, dumpformat.CRC_SPAN, off["crc32"], "<u4"),
        counter=Field(off["sequence"], "<u4"),
        gyro=vec("dtheta_rad", "rad"),
        accel=vec("dv_mps", "m/s"),
        axes=parse_frame("rfu"),
        time=Field(off["time_us"], "<u8"),
        tick_s=1e-6,
        time_unit="us",
        rate_hz=100.0,
        temperature=Field(off["temperature_centi_c"], "<i2", dumpformat.TEMPERATURE_LSB_C),
        status=Status(Field(off["status"], "<u2"), STATUS_ALL_VALID, STATUS_BIT_FAILED, True),
        frame_type=Constant(Field(off["frame_type"], "<u1"), dumpformat.FRAME_TYPE_INERTIAL),
        version=Constant(Field(off["version"], "<u1"), dumpformat.PAYLOAD_VERSION),
    )


#: The project's own 52-byte frame (docs/formats.md §1) as a layout.
OWN_LAYOUT = _own_layout()


# --- reading a [binary] table -------------------------------------------------------------


@dataclass(frozen=True)
class _Where:
    """Where a key is, for messages: the format file and the table."""

    spec: Path
    table: str

    def error(self, key: str, expected: str, got: Any = None) -> DumpFormatError:
        tail = "" if got is None else f", got {got!r}"
        return DumpFormatError(f"{self.spec.name}: [{self.table}] {key}: expected {expected}"
                               f"{tail}")


def _choice(w: _Where, key: str, value: Any, choices: Mapping[str, Any] | list[str]) -> str:
    """``value`` when it is one of ``choices`` (names), else the error saying which."""
    if not isinstance(value, str) or value not in choices:
        expected = "little or big" if choices is ENDIANS else "one of " + ", ".join(choices)
        raise w.error(key, expected, value)
    return value


def _integer(w: _Where, key: str, value: Any, lo: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise w.error(key, f"an integer >= {lo}", value)
    return value


def _number(w: _Where, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise w.error(key, "a finite number", value)
    return float(value)


def _table(w: _Where, key: str, value: Any, required: set[str], optional: set[str]
           ) -> Mapping[str, Any]:
    keys = ", ".join(sorted(required)) + (f" (and optionally {', '.join(sorted(optional))})"
                                          if optional else "")
    if not isinstance(value, Mapping):
        raise w.error(key, f"a table with {keys}", value)
    missing = required - set(value)
    extra = set(value) - required - optional
    if missing:
        raise w.error(key, f"a table with {keys}; missing {', '.join(sorted(missing))}")
    if extra:
        raise w.error(key, f"a table with {keys}; unknown key(s) {', '.join(sorted(extra))}")
    return value


def _field(w: _Where, key: str, t: Mapping[str, Any], frame_bytes: int, endian: str, *,
           offset: Any = None, type_: Any = None, scale: Any = 1.0, integer: bool = False
           ) -> Field:
    off = _integer(w, f"{key}.offset", t["offset"] if offset is None else offset)
    name = t["type"] if type_ is None else type_
    kinds = [k for k in FIELD_TYPES if not (integer and k.startswith("f"))]
    _choice(w, f"{key}.type", name, kinds)
    f = Field(off, endian + FIELD_TYPES[name], _number(w, f"{key}.scale", scale))
    if off + f.size > frame_bytes:
        raise w.error(f"{key}.offset", f"a {name} field inside the {frame_bytes}-byte frame "
                      f"(offset <= {frame_bytes - f.size})", off)
    return f


def _three(w: _Where, key: str, value: Any) -> list[Any]:
    if isinstance(value, list):
        if len(value) != 3:
            raise w.error(key, "three values (x, y, z)", value)
        return value
    return [value] * 3


def _vector(w: _Where, key: str, value: Any, frame_bytes: int, endian: str,
            units: dict[str, tuple[float, bool]]) -> Vector:
    t = _table(w, key, value, {"offset", "type", "unit"}, {"scale"})
    offsets = t["offset"]
    if not isinstance(offsets, list) or len(offsets) != 3:
        raise w.error(f"{key}.offset", "three byte offsets [x, y, z]", offsets)
    types = _three(w, f"{key}.type", t["type"])
    scales = _three(w, f"{key}.scale", t.get("scale", 1.0))
    unit = _choice(w, f"{key}.unit", t["unit"], units)
    per_unit, is_rate = units[unit]
    fields = tuple(_field(w, key, t, frame_bytes, endian, offset=o, type_=ty, scale=s)
                   for o, ty, s in zip(offsets, types, scales, strict=True))
    return Vector(fields, unit, tuple(f.scale * per_unit for f in fields),  # type: ignore[arg-type]
                  is_rate)


def _sync(w: _Where, value: Any) -> bytes:
    if not isinstance(value, str):
        raise w.error("sync", "hex bytes as a string such as \"AA 44\"", value)
    try:
        sync = bytes.fromhex(value.replace("0x", "").replace(",", " "))
    except ValueError:
        raise w.error("sync", "hex bytes such as \"AA 44\"", value) from None
    if len(sync) > 8:
        raise w.error("sync", "0 to 8 bytes (\"\": none, a bare array of rows)", value)
    return sync


def _checksum(w: _Where, value: Any, frame_bytes: int, endian: str) -> Checksum:
    if value == NONE:
        value = {"kind": NONE}
    t = _table(w, "checksum", value, {"kind"}, {"span", "offset", "endian"})
    kind = _choice(w, "checksum.kind", t["kind"], CHECKSUM_BYTES)
    if kind == "none":
        return Checksum("none", 0, 0, 0, "u1")
    for k in ("span", "offset"):
        if k not in t:
            raise w.error(f"checksum.{k}", f"a value for kind {kind}")
    span = t["span"]
    if (not isinstance(span, list) or len(span) != 2
            or not all(isinstance(x, int) and not isinstance(x, bool) for x in span)
            or not 0 <= span[0] < span[1] <= frame_bytes):
        raise w.error("checksum.span", f"[start, end] with 0 <= start < end <= {frame_bytes} "
                      "(bytes start..end-1)", span)
    order = t.get("endian", None)
    if order is not None:
        _choice(w, "checksum.endian", order, ENDIANS)
    width = CHECKSUM_BYTES[kind]
    off = _integer(w, "checksum.offset", t["offset"])
    if off + width > frame_bytes:
        raise w.error("checksum.offset", f"a {width}-byte value inside the frame (offset <= "
                      f"{frame_bytes - width})", off)
    if off < span[1] and span[0] < off + width:
        raise w.error("checksum.span", f"bytes that do not hold the checksum itself (bytes "
                      f"{off}..{off + width - 1})", span)
    prefix = ENDIANS[order] if order else endian
    return Checksum(kind, span[0], span[1], off, prefix + f"u{width}")


def _status(w: _Where, value: Any, frame_bytes: int, endian: str) -> Status:
    t = _table(w, "status", value, {"offset", "type"}, {"valid_mask", "fail_mask", "bits"})
    f = _field(w, "status", t, frame_bytes, endian, integer=True)
    if t.get("bits", PROJECT_STATUS_BITS) != PROJECT_STATUS_BITS:
        raise w.error("status.bits", f"{PROJECT_STATUS_BITS!r} (the project's status word)",
                      t["bits"])
    if "bits" in t:
        if "valid_mask" in t or "fail_mask" in t:
            raise w.error("status", "bits = \"project\" or valid_mask/fail_mask, not both")
        return Status(f, STATUS_ALL_VALID, STATUS_BIT_FAILED, True)
    valid = _integer(w, "status.valid_mask", t.get("valid_mask", 0))
    fail = _integer(w, "status.fail_mask", t.get("fail_mask", 0))
    return Status(f, valid, fail, False)


def _constant(w: _Where, key: str, value: Any, frame_bytes: int, endian: str) -> Constant:
    t = _table(w, key, value, {"offset", "type", "value"}, set())
    return Constant(_field(w, key, t, frame_bytes, endian, integer=True),
                    _integer(w, f"{key}.value", t["value"]))


#: A key's value for "not in this frame" (``checksum``, ``counter``).
NONE = "none"


def _counter(w: _Where, value: Any, frame_bytes: int, endian: str) -> Field | None:
    if value == NONE:
        return None
    counter = _field(w, "counter", _table(w, "counter", value, {"offset", "type"}, set()),
                     frame_bytes, endian)
    if counter.dtype[1:] not in ("u1", "u2", "u4"):
        raise w.error("counter.type", "an unsigned integer of at most 32 bits (u8, u16, u32) "
                      "or \"none\"", value["type"])
    return counter


def _time(w: _Where, value: Any, frame_bytes: int, endian: str) -> tuple[Field, float, str]:
    """The time field, seconds a tick and the unit's name for messages; a float field keeps
    its seconds per raw unit as its scale and is read in ns ticks."""
    t = _table(w, "time", value, {"offset", "type", "unit"}, {"scale"})
    time = _field(w, "time", t, frame_bytes, endian, scale=t.get("scale", 1.0))
    _choice(w, "time.unit", t["unit"], TIME_UNITS)
    tick_s = time.scale * TIME_UNITS[t["unit"]]
    if tick_s <= 0:
        raise w.error("time.scale", "a positive number", time.scale)
    if time.is_float:
        return Field(time.offset, time.dtype, tick_s), FLOAT_TICK_S, "ns"
    time_unit = t["unit"] if time.scale == 1.0 else f"x {time.scale:g} {t['unit']}"
    return Field(time.offset, time.dtype), tick_s, time_unit


BINARY_KEYS = {"frame_bytes", "sync", "endian", "checksum", "counter", "gyro", "accel"}
BINARY_OPTIONAL = {"time", "temperature", "status", "frame_type", "version", "rate_hz",
                   "frame"}


def parse_binary_table(table: Mapping[str, Any], spec_path: Path, *, rate_hz: float | None,
                       axes: AxisMap) -> FrameLayout:
    """The :class:`FrameLayout` of a format file's ``[binary]`` table (keys: docs/formats.md
    §7); ``rate_hz`` and ``axes`` are the common keys, read by
    :mod:`pipeline.ingest.formatspec`.

    Raises:
        DumpFormatError: a missing, unknown or bad key (file, table, key, what was expected).
    """
    w = _Where(Path(spec_path), "binary")
    missing = sorted(BINARY_KEYS - set(table))
    if missing:
        raise w.error(missing[0], "a value (required keys: " + ", ".join(sorted(BINARY_KEYS))
                      + ")")
    unknown = sorted(set(table) - BINARY_KEYS - BINARY_OPTIONAL)
    if unknown:
        raise w.error(unknown[0], "no such key (keys: " + ", ".join(
            sorted(BINARY_KEYS | BINARY_OPTIONAL)) + ")")
    n = _integer(w, "frame_bytes", table["frame_bytes"], lo=1)
    e = ENDIANS[_choice(w, "endian", table["endian"], ENDIANS)]
    sync = _sync(w, table["sync"])
    if len(sync) >= n:
        raise w.error("sync", f"fewer bytes than frame_bytes ({n})", table["sync"])
    counter = _counter(w, table["counter"], n, e)
    time: Field | None = None
    tick_s, time_unit = 1.0 / rate_hz if rate_hz else 0.0, "samples"
    if "time" in table:
        time, tick_s, time_unit = _time(w, table["time"], n, e)
    if rate_hz is None and (time is None or counter is None):
        raise w.error("rate_hz", "the sample rate [Hz] when there is no "
                      + ("time field" if time is None else "counter"))
    temperature = None
    if "temperature" in table:
        t = _table(w, "temperature", table["temperature"], {"offset", "type"}, {"scale", "unit"})
        if t.get("unit", "degC") != "degC":
            raise w.error("temperature.unit", "degC", t["unit"])
        temperature = _field(w, "temperature", t, n, e, scale=t.get("scale", 1.0))
    try:
        return FrameLayout(
            frame_bytes=n, sync=sync, checksum=_checksum(w, table["checksum"], n, e),
            counter=counter,
            gyro=_vector(w, "gyro", table["gyro"], n, e, GYRO_UNITS),
            accel=_vector(w, "accel", table["accel"], n, e, ACCEL_UNITS),
            axes=axes, time=time, tick_s=tick_s, time_unit=time_unit, rate_hz=rate_hz,
            temperature=temperature,
            status=_status(w, table["status"], n, e) if "status" in table else None,
            frame_type=(_constant(w, "frame_type", table["frame_type"], n, e)
                        if "frame_type" in table else None),
            version=(_constant(w, "version", table["version"], n, e)
                     if "version" in table else None),
        )
    except PipelineError:
        raise
    except (TypeError, ValueError) as exc:  # numpy refusing a dtype the checks let through
        raise DumpFormatError(f"{w.spec.name}: [binary]: {exc}") from None
