"""The unit's calibration passport: a TOML file of its sensor calibration.

Layout (body axes X right, Y forward, Z up; see :mod:`pipeline` for conventions)::

    [unit]          serial, model
    [calibration]   date, method, software, source_sha256, record, previous_gyro_bias_dph,
                    gyro_bias_estimate_dph, gyro_bias_sigma_dph
    [gyro]          bias_dph = [x, y, z], scale_factor_ppm = [x, y, z],
                    misalignment_rad = [[3 x 3]]
    [accelerometer] bias_ug = [x, y, z], scale_factor_ppm = [x, y, z],
                    misalignment_rad = [[3 x 3]]

The unit's increments are already compensated by its current passport, so an estimated gyro
error beta (measured - true) folds in as ``bias_new = bias_old + beta``. Every other field,
including ones this module does not know, is kept as it was (TOML comments are not).
"""

from __future__ import annotations

import copy
import datetime as dt
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import __version__
from pipeline.errors import PipelineError


def blank_passport(serial: str | None, model: str | None = None) -> dict[str, Any]:
    """A passport with zero biases, unit scale factors and no misalignment."""
    zero3 = [0.0, 0.0, 0.0]
    eye = [[0.0] * 3 for _ in range(3)]
    return {
        "unit": {"serial": serial or "unknown", "model": model or "unknown"},
        "calibration": {"date": "", "method": "none (blank passport)"},
        "gyro": {
            "bias_dph": list(zero3),
            "scale_factor_ppm": list(zero3),
            "misalignment_rad": copy.deepcopy(eye),
        },
        "accelerometer": {
            "bias_ug": list(zero3),
            "scale_factor_ppm": list(zero3),
            "misalignment_rad": copy.deepcopy(eye),
        },
    }


def load_passport(path: Path) -> dict[str, Any]:
    """Read a passport TOML; checks that ``gyro.bias_dph`` holds three numbers."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise PipelineError(f"{path}: passport file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise PipelineError(f"{path}: not a valid TOML passport: {exc}") from None
    gyro = data.get("gyro")
    if not isinstance(gyro, dict) or "bias_dph" not in gyro:
        raise PipelineError(f"{path}: passport lacks [gyro] bias_dph = [x, y, z] (deg/h)")
    bias = gyro["bias_dph"]
    if (
        not isinstance(bias, list)
        or len(bias) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in bias)
    ):
        raise PipelineError(
            f"{path}: [gyro] bias_dph: expected three numbers [x, y, z] in deg/h, got {bias!r}"
        )
    return data


def fold_gyro_bias(
    passport: dict[str, Any],
    estimate_dph: np.ndarray,
    *,
    method: str,
    sigma_dph: np.ndarray | None = None,
    source_sha256: str | None = None,
    record: str | None = None,
    date: dt.date | None = None,
) -> dict[str, Any]:
    """A new passport: ``gyro.bias_dph`` = old + estimate [deg/h]; calibration section updated
    (with the estimate and, when given, its 1 sigma [deg/h], body X, Y, Z).

    Every other field is copied unchanged.
    """
    out = copy.deepcopy(passport)
    old = np.asarray(out["gyro"]["bias_dph"], dtype=float)
    new = old + np.asarray(estimate_dph, dtype=float)
    out["gyro"]["bias_dph"] = [float(v) for v in new]
    cal = dict(out.get("calibration", {}))
    cal["date"] = (date or dt.date.today()).isoformat()
    cal["method"] = method
    cal["software"] = f"pipeline {__version__}"
    if source_sha256:
        cal["source_sha256"] = source_sha256
    if record:
        cal["record"] = record
    cal["previous_gyro_bias_dph"] = [float(v) for v in old]
    cal["gyro_bias_estimate_dph"] = [float(v) for v in np.asarray(estimate_dph, dtype=float)]
    if sigma_dph is not None:
        cal["gyro_bias_sigma_dph"] = [float(v) for v in np.asarray(sigma_dph, dtype=float)]
    out["calibration"] = cal
    return out


def dumps_passport(passport: dict[str, Any]) -> str:
    """TOML text of a passport: one table per section, arrays inline so vectors read as rows."""
    lines: list[str] = []
    _emit_table(passport, [], lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _emit_table(table: dict[str, Any], path: list[str], lines: list[str]) -> None:
    scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in table.items() if isinstance(v, dict)}
    if path and (scalars or not tables):
        lines.append("")
        lines.append("[" + ".".join(_key(p) for p in path) + "]")
    for key, value in scalars.items():
        lines.append(f"{_key(key)} = {_value(value)}")
    for key, value in tables.items():
        _emit_table(value, [*path, key], lines)


def _key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else _string(key)


def _string(text: str) -> str:
    escaped = text.replace("\\", "\\\\").replace('"', '\\"')
    escaped = re.sub(r"[\x00-\x1f\x7f]", lambda m: f"\\u{ord(m.group()):04x}", escaped)
    return f'"{escaped}"'


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value != value:
            return "nan"
        if value in (float("inf"), float("-inf")):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, dt.datetime | dt.date | dt.time):
        return value.isoformat()
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"passport value of type {type(value).__name__} cannot be written to TOML")
