"""The unit's calibration passport: a TOML file of its sensor calibration.

Layout (body axes X right, Y forward, Z up; see :mod:`pipeline` for conventions)::

    [unit]          serial, model
    [calibration]   date, method, software, source_sha256, record, previous_gyro_bias_dph,
                    gyro_bias_estimate_dph, gyro_bias_sigma_dph
    [gyro]          bias_dph = [x, y, z], scale_factor_ppm = [x, y, z],
                    misalignment_rad = [[3 x 3]]
    [accelerometer] bias_ug = [x, y, z], scale_factor_ppm = [x, y, z],
                    misalignment_rad = [[3 x 3]],
                    quadratic_ugpg2 = [x, y, z] (only where a model has it)

``quadratic_ugpg2`` is the accelerometers' quadratic term k (the ``error_model`` record's
``accel_quadratic_<i>_ugpg2``), micro-g per g^2 of standard gravity: ``df_i = k_i f_i^2``
beside the bias and the matrix, which the unit's compensation removes as
:class:`pipeline.nav.compensation.Compensation` does. A passport without it has no quadratic
term (k = 0), and a fold that has none to add leaves it out, so such a passport is written as
before the key existed.

The unit's increments are already compensated by its current passport, so an estimated gyro
error beta (measured - true) folds in as ``bias_new = bias_old + beta``. Every other field,
including ones this module does not know, is kept as it was.

Read and written with tomlkit, so a passport an operator wrote keeps its comments, key order
and layout: :func:`load_passport` returns a ``tomlkit`` document (a dict), :func:`fold_gyro_bias`
changes only the fields it sets (a comment after a changed value stays beside the new value; new
fields and the ``[calibration]`` table are appended) and :func:`dumps_passport` writes the
document back. Vectors are inline arrays, one row of three numbers; floats are written as
Python's shortest repr, so they read back bit for bit. The same input gives the same bytes.
"""

from __future__ import annotations

import copy
import datetime as dt
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import tomlkit
from tomlkit.exceptions import TOMLKitError
from tomlkit.items import Array, Table
from tomlkit.toml_document import TOMLDocument

from pipeline import __version__
from pipeline.core.errors import PipelineError
from pipeline.core.units import DPH_PER_RADPS, RATIO_PER_PPM, UG_PER_MPS2, UGPG2_PER_S2PM

#: The [accelerometer] key of the quadratic term, and the comment a new one is written with.
QUADRATIC_KEY = "quadratic_ugpg2"
QUADRATIC_COMMENT = "micro-g/g^2 (standard gravity): df_i = k_i f_i^2"


def _rows(matrix: list[list[float]]) -> Array:
    """A 3 x 3 matrix as a TOML array written one row per line."""
    out = tomlkit.array()
    for row in matrix:
        out.append([float(v) for v in row])
    return out.multiline(True)


def blank_passport(serial: str | None, model: str | None = None) -> TOMLDocument:
    """A passport with zero biases, unit scale factors and no misalignment."""
    zero3 = [0.0, 0.0, 0.0]
    eye = [[0.0] * 3 for _ in range(3)]
    doc = tomlkit.document()
    doc["unit"] = {"serial": serial or "unknown", "model": model or "unknown"}
    doc["calibration"] = {"date": "", "method": "none (blank passport)"}
    for section, bias_key in (("gyro", "bias_dph"), ("accelerometer", "bias_ug")):
        table = tomlkit.table()
        table[bias_key] = list(zero3)
        table["scale_factor_ppm"] = list(zero3)
        table["misalignment_rad"] = _rows(eye)
        doc[section] = table
    return doc


def load_passport(path: Path) -> TOMLDocument:
    """Read a passport TOML (comments and layout kept); checks that ``gyro.bias_dph`` holds
    three numbers."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
        plain = tomllib.loads(text)  # the standard parser decides what is valid TOML
        document = tomlkit.parse(text)
    except FileNotFoundError:
        raise PipelineError(f"{path}: passport file not found") from None
    except (tomllib.TOMLDecodeError, TOMLKitError, UnicodeDecodeError) as exc:
        raise PipelineError(f"{path}: not a valid TOML passport: {exc}") from None
    gyro = plain.get("gyro")
    if not isinstance(gyro, dict) or "bias_dph" not in gyro:
        raise PipelineError(f"{path}: passport lacks [gyro] bias_dph = [x, y, z] (deg/h)")
    _check_vector(path, "[gyro] bias_dph", gyro["bias_dph"], "deg/h")
    accel = plain.get("accelerometer")
    if isinstance(accel, dict) and QUADRATIC_KEY in accel:
        _check_vector(path, f"[accelerometer] {QUADRATIC_KEY}", accel[QUADRATIC_KEY],
                      "micro-g/g^2")
    return document


def _check_vector(path: Path, field: str, value: Any, unit: str) -> None:
    """Raises PipelineError unless ``value`` is three numbers."""
    if (
        not isinstance(value, list)
        or len(value) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        raise PipelineError(
            f"{path}: {field}: expected three numbers [x, y, z] in {unit}, got {value!r}"
        )


def _document(passport: Mapping[str, Any]) -> TOMLDocument:
    """A copy of ``passport`` as a tomlkit document (a document is copied with its comments)."""
    if isinstance(passport, TOMLDocument):
        return copy.deepcopy(passport)
    doc = tomlkit.document()
    for key, value in copy.deepcopy(dict(passport)).items():
        doc[key] = value
    return doc


def _floats(values: np.ndarray) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=float)]


def fold_gyro_bias(
    passport: Mapping[str, Any],
    estimate_dph: np.ndarray,
    *,
    method: str,
    sigma_dph: np.ndarray | None = None,
    source_sha256: str | None = None,
    record: str | None = None,
    date: dt.date | None = None,
) -> TOMLDocument:
    """A new passport: ``gyro.bias_dph`` = old + estimate [deg/h]; calibration section updated
    (with the estimate and, when given, its 1 sigma [deg/h], body X, Y, Z).

    Every other field, and every comment of a passport read by :func:`load_passport`, is
    copied unchanged; ``passport`` itself is not modified.
    """
    out = _document(passport)
    gyro = out["gyro"]
    old = np.asarray(gyro["bias_dph"], dtype=float)
    estimate = np.asarray(estimate_dph, dtype=float)
    gyro["bias_dph"] = _floats(old + estimate)
    if not isinstance(out.get("calibration"), Table):
        out["calibration"] = tomlkit.table()
    cal = out["calibration"]
    cal["date"] = (date or dt.date.today()).isoformat()
    cal["method"] = method
    cal["software"] = f"pipeline {__version__}"
    if source_sha256:
        cal["source_sha256"] = source_sha256
    if record:
        cal["record"] = record
    cal["previous_gyro_bias_dph"] = _floats(old)
    cal["gyro_bias_estimate_dph"] = _floats(estimate)
    if sigma_dph is not None:
        cal["gyro_bias_sigma_dph"] = _floats(sigma_dph)
    return out


def dumps_passport(passport: Mapping[str, Any]) -> str:
    """TOML text of a passport: a document read or folded here keeps its comments and layout;
    a plain dict is written one table per section, arrays inline so vectors read as rows."""
    text = _document(passport).as_string()
    return text if text.endswith("\n") else text + "\n"


def _sensor(table: Any, bias_key: str) -> tuple[np.ndarray, np.ndarray]:
    """(bias (3,), I + B (3, 3)) of a passport's [gyro] or [accelerometer] table (missing
    fields: zero)."""
    bias = np.asarray(table.get(bias_key, [0.0] * 3), dtype=float)
    scale = np.asarray(table.get("scale_factor_ppm", [0.0] * 3), dtype=float) * RATIO_PER_PPM
    mis = np.asarray(table.get("misalignment_rad", [[0.0] * 3] * 3), dtype=float)
    mis = mis - np.diag(np.diag(mis))
    return bias, np.eye(3) + np.diag(scale) + mis


def _set_sensor(table: Any, bias_key: str, bias: np.ndarray, matrix: np.ndarray) -> None:
    table[bias_key] = _floats(bias)
    table["scale_factor_ppm"] = _floats((np.diag(matrix) - 1.0) / RATIO_PER_PPM)
    off = matrix - np.diag(np.diag(matrix))
    table["misalignment_rad"] = _rows([_floats(row) for row in off])


def _fold_quadratic(table: Any, k_ugpg2: np.ndarray) -> None:
    """Fold the model's quadratic term k [micro-g/g^2] (zero where it has none) into the
    [accelerometer] ``table``: k_new = k0 + k.

    The unit compensates with its passport (a0, I + A0, k0), so the raw force is
    (I + A0) f_c + a0 + k0 f_c^2 of its output f_c, and the fit finds f_c = (I + A) f + a + k f^2.
    Substituted, the raw force's quadratic part is k0 f^2 + k f^2 up to A0 k f^2 and
    2 k0 f (A f + a): products of two small terms, below 0.2 micro-g for matrices of 1e-3,
    biases of 1000 micro-g and k up to 50 micro-g/g^2 (a plant's worst), where the model's own
    form has no room for them (A0 k f^2 couples one axis' term into another's). Written only
    when the model has a term or the passport had one, so that a passport without it and a
    model without it give the passport of before.
    """
    k = np.asarray(k_ugpg2, dtype=float)
    if QUADRATIC_KEY not in table and not np.any(k != 0.0):
        return
    new = _floats(np.asarray(table.get(QUADRATIC_KEY, [0.0] * 3), dtype=float) + k)
    if QUADRATIC_KEY in table:
        table[QUADRATIC_KEY] = new  # its comment, if any, stays beside the new value
    else:
        item = tomlkit.item(new)
        item.comment(QUADRATIC_COMMENT)
        item.trivia.comment_ws = "  "
        table[QUADRATIC_KEY] = item


def fold_error_model(passport: Mapping[str, Any], model: Any, *,
                     not_observable: Sequence[str] = (), source_sha256: str | None = None,
                     record: str | None = None, date: dt.date | None = None) -> TOMLDocument:
    """A new passport with the whole error model of a multi-position record folded in.

    The unit's increments are compensated by the old passport (bias b0, matrix I + B0), so the
    fitted model (b, I + B) is of what that leaves: the measured rate is
    (I + B0)((I + B) w + b) + b0, i.e. I + B_new = (I + B0)(I + B), b_new = b0 + (I + B0) b
    (likewise the accelerometers; exact, not to first order). The accelerometers' quadratic
    term adds, k_new = k0 + k (:func:`_fold_quadratic`). A coefficient that is not
    observable adds nothing (its old value stays); the calibration section lists them
    (``not_observable``, the ``error_model`` record's keys) and the gauge. ``model``: a
    :class:`pipeline.nav.multiposition.ErrorModel`. Comments are kept.
    """
    out = _document(passport)
    c = model.compensation()
    for section, bias_key, bias, matrix, unit in (
            ("gyro", "bias_dph", c.gyro_bias_radps, c.gyro_matrix, DPH_PER_RADPS),
            ("accelerometer", "bias_ug", c.accel_bias_mps2, c.accel_matrix, UG_PER_MPS2)):
        if not isinstance(out.get(section), Table):
            out[section] = tomlkit.table()
        old_bias, old_m = _sensor(out[section], bias_key)
        new_m = old_m @ (np.eye(3) + matrix)
        new_bias = old_bias + old_m @ (bias * unit)
        _set_sensor(out[section], bias_key, new_bias, new_m)
    _fold_quadratic(out["accelerometer"], c.accel_quadratic_s2pm * UGPG2_PER_S2PM)
    if not isinstance(out.get("calibration"), Table):
        out["calibration"] = tomlkit.table()
    cal = out["calibration"]
    cal["date"] = (date or dt.date.today()).isoformat()
    cal["method"] = "multiposition error model"
    cal["software"] = f"pipeline {__version__}"
    if source_sha256:
        cal["source_sha256"] = source_sha256
    if record:
        cal["record"] = record
    cal["gauge"] = model.gauge
    cal["not_observable"] = list(not_observable)
    return out

