"""Bulk numpy CDR encoders and decoders of the archive's message types.

Encoding: little-endian CDR (XCDR1 as ROS 2 uses it) with the 4-byte encapsulation header
``00 01 00 00``; every primitive is aligned to its own size counted from the end of that header;
strings are a u32 length (bytes + 1), the UTF-8 bytes and a NUL; no padding after the last field
(byte for byte what mcap-ros2-support writes).

With constant strings per channel (``frame_id``, ``method``) a message type has a fixed layout,
so N messages are one ``(N, size)`` uint8 array built through a numpy structured dtype with
explicit offsets: no per-message Python. Decoders read such a contiguous buffer back into
columns. Variable messages (``rcl_interfaces/msg/Log``) use the per-message functions
:func:`encode_one` / :func:`decode_one` built on the same layouts.

Decoded columns: ``stamp_ns`` (N,) int64 (header or stamp time), then each field by its ROS
name; nested fixed messages become float64 columns of their components (``orientation`` (N, 4)
as x, y, z, w; ``angular_velocity`` (N, 3) as x, y, z; ...); constant strings as one ``str``.
Units are those of the messages: rad/s, m/s^2, deg C, deg/h and so on (see schemas/README.md).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any, TypeAlias

import numpy as np

from pipeline.archive import schemas as sch
from pipeline.core.errors import ArchiveError
from pipeline.core.sequence import SEQUENCE_MODULUS
from pipeline.core.units import NS_PER_S

CDR_LE_HEADER = b"\x00\x01\x00\x00"

#: Decoded columns, field name -> numpy array (numeric fields, one row per message), str
#: (:func:`decode`: a string field, constant over the messages) or list[str]
#: (:func:`decode_many`). Which one a name holds is fixed by its schema, not by the type.
Columns: TypeAlias = dict[str, Any]

#: Field spec per schema: (name, numpy base type, count); count 0 = scalar; type "str" = string.
_STAMP = (("stamp_sec", "<i4", 0), ("stamp_nanosec", "<u4", 0))
_HEADER = (*_STAMP, ("frame_id", "str", 0))
SPECS: dict[str, tuple[tuple[str, str, int], ...]] = {
    sch.IMU: (
        *_HEADER,
        ("orientation", "<f8", 4),
        ("orientation_covariance", "<f8", 9),
        ("angular_velocity", "<f8", 3),
        ("angular_velocity_covariance", "<f8", 9),
        ("linear_acceleration", "<f8", 3),
        ("linear_acceleration_covariance", "<f8", 9),
    ),
    sch.TEMPERATURE: (*_HEADER, ("temperature", "<f8", 0), ("variance", "<f8", 0)),
    sch.VECTOR3_STAMPED: (*_HEADER, ("vector", "<f8", 3)),
    sch.QUATERNION_STAMPED: (*_HEADER, ("quaternion", "<f8", 4)),
    sch.GYRO_BIAS_ESTIMATE: (
        *_HEADER,
        ("method", "str", 0),
        ("bias_dph", "<f8", 3),
        ("sigma_dph", "<f8", 3),
        ("window_start_s", "<f8", 0),
        ("window_end_s", "<f8", 0),
        ("k1_per_s", "<f8", 0),
        ("k2_per_m", "<f8", 0),
        ("k3_per_s", "<f8", 0),
    ),
    sch.IMU_STATUS: (
        *_STAMP,
        ("status", "<u2", 0),
        ("sequence_first", "<u4", 0),
        ("sequence_last", "<u4", 0),
        ("sample_count", "<u4", 0),
    ),
    sch.LOG: (
        *_STAMP,
        ("level", "u1", 0),
        ("name", "str", 0),
        ("msg", "str", 0),
        ("file", "str", 0),
        ("function", "str", 0),
        ("line", "<u4", 0),
    ),
}

#: Schemas whose strings vary from message to message: decoded one by one (few messages).
VARIABLE = frozenset({sch.LOG})


def _spec(schema_name: str) -> tuple[tuple[str, str, int], ...]:
    try:
        return SPECS[schema_name]
    except KeyError:
        raise ArchiveError(
            f"no CDR codec for schema {schema_name!r}; known: {', '.join(SPECS)}"
        ) from None


def string_fields(schema_name: str) -> tuple[str, ...]:
    """Names of the string fields of a schema, in order."""
    return tuple(name for name, kind, _ in _spec(schema_name) if kind == "str")


@lru_cache(maxsize=256)
def layout(schema_name: str, string_sizes: tuple[int, ...] = ()) -> np.dtype:
    """Structured dtype of one whole CDR message (header included) with explicit offsets.

    ``string_sizes`` are the encoded sizes (UTF-8 bytes + 1 for the NUL) of the string fields in
    order. String ``s`` becomes two fields: ``s__len`` (u4) and ``s`` (``S<size>``).
    """
    names: list[str] = ["_encapsulation"]
    formats: list[object] = [("u1", (4,))]
    offsets: list[int] = [0]
    pos = 0  # position in the body, after the 4-byte encapsulation header
    sizes = iter(string_sizes)

    def add(name: str, fmt: object, align: int, size: int) -> None:
        nonlocal pos
        pos += -pos % align
        names.append(name)
        formats.append(fmt)
        offsets.append(4 + pos)
        pos += size

    for name, kind, count in _spec(schema_name):
        if kind == "str":
            try:
                n = next(sizes)
            except StopIteration:
                raise ValueError(f"{schema_name}: no size given for string {name}") from None
            add(f"{name}__len", "<u4", 4, 4)
            add(name, f"S{n}", 1, n)
        else:
            item = np.dtype(kind).itemsize
            fmt = kind if count == 0 else (kind, (count,))
            add(name, fmt, item, item * max(count, 1))
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": 4 + pos})


def message_size(schema_name: str, strings: Mapping[str, str] | None = None) -> int:
    """Encoded size in bytes of one message with the given constant strings."""
    return layout(schema_name, _string_sizes(schema_name, strings or {})).itemsize


def _string_sizes(schema_name: str, strings: Mapping[str, str]) -> tuple[int, ...]:
    return tuple(len(strings.get(name, "").encode()) + 1 for name in string_fields(schema_name))


def split_stamp(stamp_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sec int32, nanosec uint32) of ROS builtin_interfaces/Time from int64 nanoseconds."""
    ns = np.asarray(stamp_ns, dtype=np.int64)
    sec, nanosec = np.divmod(ns, NS_PER_S)
    if sec.size and (sec.min() < np.iinfo(np.int32).min or sec.max() > np.iinfo(np.int32).max):
        raise ArchiveError("time stamp out of the int32 seconds range of builtin_interfaces/Time")
    return sec.astype(np.int32), nanosec.astype(np.uint32)


def join_stamp(sec: np.ndarray, nanosec: np.ndarray) -> np.ndarray:
    """int64 nanoseconds from ROS (sec, nanosec)."""
    return np.asarray(sec, dtype=np.int64) * NS_PER_S + np.asarray(nanosec, dtype=np.int64)


def encode(
    schema_name: str,
    stamp_ns: np.ndarray,
    fields: Mapping[str, object],
    strings: Mapping[str, str] | None = None,
) -> np.ndarray:
    """Encode N messages of one fixed layout into an ``(N, size)`` uint8 array.

    ``stamp_ns`` (N,) int64 is the header (or stamp) time; ``fields`` maps every non-string
    field to an array broadcastable to (N,) or (N, count); missing fields are 0. ``strings``
    are the constant string fields (missing ones are empty).
    """
    strings = dict(strings or {})
    for name in strings:
        if name not in string_fields(schema_name):
            raise ValueError(f"{schema_name}: {name!r} is not a string field")
    dtype = layout(schema_name, _string_sizes(schema_name, strings))
    stamp = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    n = stamp.shape[0]
    # One row of what is the same in every message (header, strings, constant fields, zero
    # padding), copied into all rows as bytes; then the fields that differ per row. Why: each
    # field assigned to all N rows is a strided pass over N x itemsize bytes, and
    # sensor_msgs/Imu is 355 bytes of which 56 differ. Measured on the 2-core target machine,
    # 11.5 M Imu messages in ingest's blocks of 65,536: 0.76-0.79 s against 1.35-1.48 s
    # filling every field per row, the same bytes.
    head = np.zeros(1, dtype=dtype)
    head["_encapsulation"] = np.frombuffer(CDR_LE_HEADER, dtype=np.uint8)
    for name in string_fields(schema_name):
        raw = strings.get(name, "").encode()
        head[f"{name}__len"] = len(raw) + 1
        head[name] = raw
    known = set(dtype.names or ())
    per_row: dict[str, np.ndarray] = {}
    for name, value in fields.items():
        if name not in known or name.endswith("__len") or name in string_fields(schema_name):
            raise ValueError(f"{schema_name}: unknown numeric field {name!r}")
        array = np.asarray(value)
        if array.ndim <= len(dtype[name].shape):  # broadcast to every row alike
            head[name] = array
        else:
            per_row[name] = array
    raw_rows = np.empty((n, dtype.itemsize), dtype=np.uint8)
    raw_rows[:] = head.view(np.uint8)
    out = raw_rows.view(dtype).reshape(n)
    out["stamp_sec"], out["stamp_nanosec"] = split_stamp(stamp)
    for name, array in per_row.items():
        out[name] = array
    return raw_rows


def _check_buffer(schema_name: str, buf: np.ndarray) -> np.ndarray:
    """An (N, size) uint8 array whose rows are contiguous (rows may be strided: no copy)."""
    buf = np.asarray(buf)
    if buf.dtype != np.uint8 or buf.ndim != 2:
        raise ValueError("expected an (N, size) uint8 buffer")
    return buf if buf.strides[1] == 1 else np.ascontiguousarray(buf)


def _sizes_from_first(schema_name: str, first: np.ndarray) -> tuple[int, ...]:
    """Walk one encoded message to find its string sizes (which fix the layout)."""
    sizes: list[int] = []
    pos = 0
    body = first[4:]
    for _name, kind, count in _spec(schema_name):
        if kind == "str":
            pos += -pos % 4
            if pos + 4 > body.size:
                raise ArchiveError(f"{schema_name}: message of {first.size} bytes is too short")
            n = int(body[pos : pos + 4].view("<u4")[0])
            sizes.append(n)
            pos += 4 + n
        else:
            item = np.dtype(kind).itemsize
            pos += -pos % item
            pos += item * max(count, 1)
    return tuple(sizes)


def decode(
    schema_name: str, buf: np.ndarray, columns: Sequence[str] | None = None
) -> Columns:
    """Decode an ``(N, size)`` uint8 buffer of one fixed layout into columns.

    ``columns`` limits the output to those fields (``stamp_ns`` is always there).
    The layout (string sizes) is read from the first message and every message must share it;
    ArchiveError otherwise, or if a message is not little-endian CDR.
    """
    buf = _check_buffer(schema_name, buf)
    n, size = buf.shape
    if n == 0:
        return _empty_columns(schema_name)
    if size < 4:
        raise ArchiveError(f"{schema_name}: messages of {size} bytes have no CDR header")
    head = buf[:, :4]
    if not (head == np.frombuffer(CDR_LE_HEADER, dtype=np.uint8)).all():
        raise ArchiveError(
            f"{schema_name}: message without the little-endian CDR header 00 01 00 00"
        )
    dtype = layout(schema_name, _sizes_from_first(schema_name, buf[0]))
    if dtype.itemsize != size:
        raise ArchiveError(
            f"{schema_name}: messages of {size} bytes, expected {dtype.itemsize} for this layout"
        )
    rec = buf.view(dtype)[:, 0]  # rows stay where they are (e.g. inside MCAP Message records)
    out: Columns = {"stamp_ns": join_stamp(rec["stamp_sec"], rec["stamp_nanosec"])}
    for name, kind, _count in _spec(schema_name):
        if name in ("stamp_sec", "stamp_nanosec") or (columns is not None and name not in columns):
            continue
        if kind == "str":
            lens = rec[f"{name}__len"]
            values = rec[name]
            if (lens != lens[0]).any() or (values != values[0]).any():
                raise ArchiveError(f"{schema_name}: field {name} is not constant over the messages")
            out[name] = values[0].decode()
        else:
            out[name] = rec[name].copy()
    return out


def _empty_columns(schema_name: str) -> Columns:
    dtype = layout(schema_name, tuple(1 for _ in string_fields(schema_name)))
    out: Columns = {"stamp_ns": np.zeros(0, dtype=np.int64)}
    for name, kind, _ in _spec(schema_name):
        if name in ("stamp_sec", "stamp_nanosec"):
            continue
        if kind == "str":
            out[name] = ""
        else:
            base = dtype[name]
            out[name] = np.zeros((0, *base.shape), dtype=base.base)
    return out


def encode_one(schema_name: str, stamp_ns: int, values: Mapping[str, object]) -> bytes:
    """Encode one message of any layout (strings taken from ``values``); for few messages."""
    strings = {k: str(v) for k, v in values.items() if k in string_fields(schema_name)}
    numeric = {k: v for k, v in values.items() if k not in strings}
    return encode(schema_name, np.array([stamp_ns]), numeric, strings).tobytes()


def decode_one(schema_name: str, data: bytes) -> dict[str, Any]:
    """Decode one message of any layout into a dict of Python values (arrays for arrays)."""
    buf = np.frombuffer(data, dtype=np.uint8)
    if buf.size < 4 or bytes(buf[:4]) != CDR_LE_HEADER:
        raise ArchiveError(f"{schema_name}: message without the little-endian CDR header")
    try:
        dtype = layout(schema_name, _sizes_from_first(schema_name, buf))
    except ArchiveError:
        raise
    if dtype.itemsize > buf.size:
        raise ArchiveError(f"{schema_name}: message of {buf.size} bytes, expected {dtype.itemsize}")
    cols = decode(schema_name, buf[: dtype.itemsize].reshape(1, -1))
    return {
        k: (
            v[0].item()
            if isinstance(v, np.ndarray) and v.ndim == 1
            else v[0]
            if isinstance(v, np.ndarray)
            else v
        )
        for k, v in cols.items()
    }


def decode_many(schema_name: str, payloads: Sequence[bytes]) -> Columns:
    """Decode messages of varying layout one by one; numeric columns stacked, strings as lists."""
    rows = [decode_one(schema_name, p) for p in payloads]
    if not rows:
        empty = _empty_columns(schema_name)
        return {k: ([] if isinstance(v, str) else v) for k, v in empty.items()}
    out: Columns = {}
    for key in rows[0]:
        values = [r[key] for r in rows]
        out[key] = values if isinstance(values[0], str) else np.array(values)
    return out


# --- typed encoders of the channel table ----------------------------------------------------


def encode_imu(
    stamp_ns: np.ndarray,
    angular_velocity_radps: np.ndarray,
    linear_acceleration_mps2: np.ndarray,
    *,
    frame_id: str = sch.FRAME_BODY,
    angular_velocity_covariance: np.ndarray | None = None,
    linear_acceleration_covariance: np.ndarray | None = None,
) -> np.ndarray:
    """sensor_msgs/msg/Imu: mean rates over each sample, body frame (X right, Y fwd, Z up).

    Orientation unknown: quaternion (0, 0, 0, 1) with orientation_covariance[0] = -1.
    Covariances (9,) or (N, 9), row major, [(rad/s)^2] and [(m/s^2)^2]; 0 = unknown.
    """
    fields: dict[str, object] = {
        "orientation": np.array([0.0, 0.0, 0.0, 1.0]),
        "orientation_covariance": np.array([-1.0, 0, 0, 0, 0, 0, 0, 0, 0]),
        "angular_velocity": angular_velocity_radps,
        "linear_acceleration": linear_acceleration_mps2,
    }
    if angular_velocity_covariance is not None:
        fields["angular_velocity_covariance"] = angular_velocity_covariance
    if linear_acceleration_covariance is not None:
        fields["linear_acceleration_covariance"] = linear_acceleration_covariance
    return encode(sch.IMU, stamp_ns, fields, {"frame_id": frame_id})


def encode_temperature(
    stamp_ns: np.ndarray,
    temperature_c: np.ndarray,
    *,
    variance_c2: float = 0.0,
    frame_id: str = sch.FRAME_BODY,
) -> np.ndarray:
    """sensor_msgs/msg/Temperature [deg C]; variance [deg C^2], 0 = unknown."""
    return encode(
        sch.TEMPERATURE,
        stamp_ns,
        {"temperature": temperature_c, "variance": variance_c2},
        {"frame_id": frame_id},
    )


def encode_vector3_stamped(
    stamp_ns: np.ndarray, vector: np.ndarray, *, frame_id: str = sch.FRAME_NAV
) -> np.ndarray:
    """geometry_msgs/msg/Vector3Stamped, vector (N, 3) in the frame named by frame_id."""
    return encode(sch.VECTOR3_STAMPED, stamp_ns, {"vector": vector}, {"frame_id": frame_id})


def encode_quaternion_stamped(
    stamp_ns: np.ndarray, quaternion_xyzw: np.ndarray, *, frame_id: str = sch.FRAME_NAV
) -> np.ndarray:
    """geometry_msgs/msg/QuaternionStamped, (N, 4) in ROS order x, y, z, w."""
    return encode(
        sch.QUATERNION_STAMPED, stamp_ns, {"quaternion": quaternion_xyzw}, {"frame_id": frame_id}
    )


def encode_gyro_bias_estimate(
    stamp_ns: np.ndarray,
    bias_dph: np.ndarray,
    sigma_dph: np.ndarray,
    *,
    method: str,
    window_start_s: np.ndarray | float,
    window_end_s: np.ndarray | float,
    k1_per_s: np.ndarray | float = 0.0,
    k2_per_m: np.ndarray | float = 0.0,
    k3_per_s: np.ndarray | float = 0.0,
    frame_id: str = sch.FRAME_BODY,
) -> np.ndarray:
    """sins_calib/msg/GyroBiasEstimate: bias and 1-sigma (N, 3) per body axis [deg/h]."""
    return encode(
        sch.GYRO_BIAS_ESTIMATE,
        stamp_ns,
        {
            "bias_dph": bias_dph,
            "sigma_dph": sigma_dph,
            "window_start_s": window_start_s,
            "window_end_s": window_end_s,
            "k1_per_s": k1_per_s,
            "k2_per_m": k2_per_m,
            "k3_per_s": k3_per_s,
        },
        {"frame_id": frame_id, "method": method},
    )


def encode_imu_status(
    stamp_ns: np.ndarray,
    status: np.ndarray,
    sequence_first: np.ndarray,
    sequence_last: np.ndarray,
    sample_count: np.ndarray,
) -> np.ndarray:
    """sins_calib/msg/ImuStatus: one message per span of constant status (sequence u32)."""
    return encode(
        sch.IMU_STATUS,
        stamp_ns,
        {
            "status": np.asarray(status).astype(np.uint16),
            "sequence_first": np.asarray(sequence_first).astype(np.int64) % SEQUENCE_MODULUS,
            "sequence_last": np.asarray(sequence_last).astype(np.int64) % SEQUENCE_MODULUS,
            "sample_count": sample_count,
        },
    )


def encode_log(
    stamp_ns: int,
    *,
    level: int,
    name: str,
    msg: str,
    file: str = "",
    function: str = "",
    line: int = 0,
) -> bytes:
    """rcl_interfaces/msg/Log, one message (variable size)."""
    return encode_one(
        sch.LOG,
        stamp_ns,
        {
            "level": level,
            "name": name,
            "msg": msg,
            "file": file,
            "function": function,
            "line": line,
        },
    )
