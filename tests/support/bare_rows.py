"""Bare arrays of rows, and the format file that describes them: six little-endian float32 (gyro
increments [rad], accelerometer increments [m/s], body RFU) and a time [s] after them, with no
sync, counter or checksum (a logger's raw struct dump)."""

from __future__ import annotations

import numpy as np

#: Bytes of the six float32 increments before the time.
TIME_OFFSET = 24


def rows_dtype(time_type: str) -> np.dtype:
    """The row of a time stored as ``time_type`` ("f32" or "f64") seconds."""
    return np.dtype([("gyro", "<f4", 3), ("accel", "<f4", 3),
                     ("time", f"<f{int(time_type[1:]) // 8}")])


def rows_toml(time_type: str) -> str:
    """The ``[binary]`` table of those rows (:func:`rows_dtype`) at 100 Hz."""
    return f"""
[binary]
frame_bytes = {rows_dtype(time_type).itemsize}
sync = ""
endian = "little"
checksum = "none"
counter = "none"
rate_hz = 100.0
time = {{ offset = {TIME_OFFSET}, type = "{time_type}", unit = "s" }}
gyro = {{ offset = [0, 4, 8], type = "f32", unit = "rad" }}
accel = {{ offset = [12, 16, 20], type = "f32", unit = "m/s" }}
"""
