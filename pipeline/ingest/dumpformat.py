"""The unit's binary frame layout (docs/formats.md §1), shared by the simulator and ingest.

52-byte little-endian frames, no file header, each starting with the sync bytes AA 44
(:data:`pipeline.core.vocabulary.SYNC`); CRC-32 (zlib.crc32) over bytes 0..47.
"""

from __future__ import annotations

import numpy as np

FRAME_SIZE = 52
FRAME_TYPE_INERTIAL = 0x01
PAYLOAD_VERSION = 1
CRC_SPAN = 48
TEMPERATURE_LSB_C = 0.01

#: numpy structured dtype of one frame, field names as in the spec table.
FRAME_DTYPE = np.dtype(
    [
        ("sync", "u1", (2,)),
        ("frame_type", "u1"),
        ("version", "u1"),
        ("sequence", "<u4"),
        ("time_us", "<u8"),
        ("dtheta_rad", "<f4", (3,)),
        ("dv_mps", "<f4", (3,)),
        ("temperature_centi_c", "<i2"),
        ("status", "<u2"),
        ("reserved", "<u4"),
        ("crc32", "<u4"),
    ]
)
assert FRAME_DTYPE.itemsize == FRAME_SIZE

#: Text export column names (docs/formats.md §2).
TEXT_COLUMNS = (
    "time_s",
    "gyro_x_dps",
    "gyro_y_dps",
    "gyro_z_dps",
    "acc_x_mps2",
    "acc_y_mps2",
    "acc_z_mps2",
    "temp_c",
)
