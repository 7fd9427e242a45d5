"""The ``truth`` metadata record: a simulated record's truth, as ingest copies it in.

The simulator's truth file (``DUMP.truth.json``) flattened to strings (:func:`truth_record`):
nested objects as dotted keys, 3-vectors of numbers as ``<key>.x``, ``.y``, ``.z`` (body X
right, Y forward, Z up), other lists as JSON text, numbers as ``repr``, ``null``/``true``/
``false`` as JSON writes them. The keys the pipeline reads back are the true biases:
``effective_gyro_bias_dph.<axis>`` (what a static method sees at this orientation [deg/h]) and
``gyro_bias_dph.<axis>`` (the constant part [deg/h]); every other key is the simulator's and is
kept as written.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pipeline.archive.metadata.fields import axis_keys
from pipeline.core.vocabulary import AXIS_KEYS

#: The true effective and constant gyro bias, body X, Y, Z [deg/h].
EFFECTIVE_GYRO_BIAS_KEYS = axis_keys("effective_gyro_bias_dph.{axis}")
GYRO_BIAS_KEYS = axis_keys("gyro_bias_dph.{axis}")
KEYS: tuple[str, ...] = (*EFFECTIVE_GYRO_BIAS_KEYS, *GYRO_BIAS_KEYS)


def _scalar(value: object) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def truth_record(truth: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """A truth dict as the record's string map (module docstring), in the dict's order."""
    out: dict[str, str] = {}
    for key, value in truth.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(truth_record(value, f"{name}."))
        elif (
            isinstance(value, list)
            and len(value) == 3
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        ):
            for axis, v in zip(AXIS_KEYS, value, strict=True):
                out[f"{name}.{axis}"] = _scalar(float(v))
        elif isinstance(value, list):
            out[name] = json.dumps(value)
        else:
            out[name] = _scalar(value)
    return out


def _bias(record: Mapping[str, str], keys: tuple[str, str, str]
          ) -> tuple[float, float, float] | None:
    """The finite triple of ``keys``, None when a key is missing or not a finite number."""
    try:
        x, y, z = (float(record[k]) for k in keys)
    except (KeyError, ValueError):
        return None
    return (x, y, z) if all(math.isfinite(v) for v in (x, y, z)) else None


@dataclass(frozen=True)
class TruthRecord:
    """A ``truth`` record: the true gyro biases read, and every key as written.

    Attributes:
        entries: The record's string map, in its order (the simulator's truth, flattened).
    """

    entries: Mapping[str, str]

    @classmethod
    def of_truth(cls, truth: Mapping[str, Any]) -> TruthRecord:
        """The record of a simulator truth dict (:func:`truth_record`)."""
        return cls(truth_record(truth))

    @classmethod
    def from_record(cls, record: Mapping[str, str]) -> TruthRecord:
        """The value of a record read from an archive."""
        return cls(dict(record))

    def to_record(self) -> dict[str, str]:
        """The string map to write."""
        return dict(self.entries)

    @property
    def effective_gyro_bias_dph(self) -> tuple[float, float, float] | None:
        """The true effective gyro bias, body X, Y, Z [deg/h], None when not held (or not
        finite numbers)."""
        return _bias(self.entries, EFFECTIVE_GYRO_BIAS_KEYS)

    @property
    def gyro_bias_dph(self) -> tuple[float, float, float] | None:
        """The true constant gyro bias, body X, Y, Z [deg/h], None when not held."""
        return _bias(self.entries, GYRO_BIAS_KEYS)

    @property
    def bias_dph(self) -> tuple[float, float, float] | None:
        """The bias a static estimate is compared with: the effective one when the record holds
        its keys, else the constant one (None when not finite numbers)."""
        if all(k in self.entries for k in EFFECTIVE_GYRO_BIAS_KEYS):
            return self.effective_gyro_bias_dph
        return self.gyro_bias_dph
