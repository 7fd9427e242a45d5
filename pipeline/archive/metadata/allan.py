"""The ``allan`` metadata record: the Allan deviation curves the ``noise`` record was fitted to,
so the certificate draws them without reading ``/imu/data`` again (:func:`allan_record`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline.archive.metadata.fields import RecordFields
from pipeline.core.errors import ArchiveError
from pipeline.core.units import DPH_PER_RADPS, MPS2_PER_UG
from pipeline.core.vocabulary import ALLAN_RECORD, AXIS_KEYS

if TYPE_CHECKING:  # types only: the certificate reads this record without loading the
    # analysis (scipy, numba)
    from pipeline.nav.noise import NoiseAnalysis

#: Sensors of the ``allan`` record, the unit their curves are in there and the factor from SI
#: (rad/s for gyros, m/s^2 for accelerometers) to it: deg/h and micro-g, as the noise record.
ALLAN_UNITS: tuple[tuple[str, str, float], ...] = (
    ("gyro", "dph", DPH_PER_RADPS),
    ("accel", "ug", 1.0 / MPS2_PER_UG),
)


@dataclass(frozen=True)
class AllanCurves:
    """The overlapping Allan deviation of the six body axes with what the fit made of it.

    taus_s (T,) [s]; per sensor ("gyro" in deg/h, "accel" in micro-g): ``band[sensor]``
    (3, T, 3): the Allan deviation, the low and the high end of its 68 % interval (chi-square on
    the equivalent degrees of freedom), axis X, Y, Z last; ``model[sensor]`` (T, 3): the fitted
    model's deviation at each tau; ``bias_instability_tau_s[sensor]`` (3,): tau of the fitted
    ADEV minimum per axis [s]; ``edf[sensor]`` (T, 3): the degrees of freedom per tau.
    ``n_samples`` increments at ``period_s`` [s] were analysed; ``max_tau_s`` the longest tau.
    """

    taus_s: np.ndarray
    band: dict[str, np.ndarray]
    model: dict[str, np.ndarray]
    bias_instability_tau_s: dict[str, np.ndarray]
    edf: dict[str, np.ndarray]
    n_samples: int
    period_s: float
    max_tau_s: float


def allan_curves(analysis: NoiseAnalysis) -> AllanCurves:
    """The curves of ``analysis`` in the record's units (:class:`AllanCurves`)."""
    taus = np.asarray(analysis.allan.taus_s, float)
    band, model, tau_b, edf = {}, {}, {}, {}
    for sensor, _unit, scale in ALLAN_UNITS:
        axes = analysis.axes(sensor)
        band[sensor] = np.stack([np.stack(analysis.adev_band(sensor, i), axis=0)
                                 for i in range(3)], axis=-1) * scale
        model[sensor] = np.stack([np.sqrt(np.maximum(ax.model_avar(taus), 0.0))
                                  for ax in axes], axis=-1) * scale
        tau_b[sensor] = np.array([float(ax.bias_instability_tau_s) for ax in axes])
        edf[sensor] = np.stack([np.asarray(ax.edf, float) for ax in axes], axis=-1)
    return AllanCurves(taus_s=taus, band=band, model=model, bias_instability_tau_s=tau_b,
                       edf=edf, n_samples=int(analysis.allan.n_samples),
                       period_s=float(analysis.allan.period_s),
                       max_tau_s=float(analysis.max_tau_s))


def _key(sensor: str, what: str, axis: str, unit: str) -> str:
    return f"{sensor}_{what}_{axis}_{unit}" if unit else f"{sensor}_{what}_{axis}"


#: (name in the record, field of AllanCurves, row of the band or None, has a unit).
_ALLAN_SERIES = (("adev", "band", 0, True), ("adev_lo", "band", 1, True),
                 ("adev_hi", "band", 2, True), ("model_adev", "model", None, True),
                 ("edf", "edf", None, False))


def _tau_key(sensor: str, axis: str) -> str:
    """``<sensor>_bias_instability_tau_<axis>_s``: tau of the fitted minimum [s]."""
    return f"{sensor}_bias_instability_tau_{axis}_s"


#: The keys that are not per sensor and axis, in the record's order.
SCALAR_KEYS = ("taus_s", "m", "stride", "count", "n_samples", "period_s", "max_tau_s")


def allan_keys() -> tuple[str, ...]:
    """Every key of the record, in its order (:func:`allan_record`)."""
    keys = list(SCALAR_KEYS)
    for sensor, unit, _scale in ALLAN_UNITS:
        for axis in AXIS_KEYS:
            keys += [_key(sensor, name, axis, unit if has_unit else "")
                     for name, _field, _row, has_unit in _ALLAN_SERIES]
            keys.append(_tau_key(sensor, axis))
    return tuple(keys)


def allan_record(analysis: NoiseAnalysis) -> dict[str, str]:
    """The ``allan`` metadata record of ``analysis`` (the one the ``noise`` record is fitted on).

    Keys: ``taus_s``, ``m`` (cluster sizes), ``stride``, ``count`` (positions summed): JSON
    arrays over the octave taus; ``n_samples``, ``period_s``, ``max_tau_s``; and for each
    sensor and body axis x, y, z, JSON arrays over the same taus: ``gyro_adev_{axis}_dph``
    with ``gyro_adev_lo_{axis}_dph`` and ``gyro_adev_hi_{axis}_dph`` (its 68 % interval),
    ``gyro_model_adev_{axis}_dph`` (the fitted model), ``gyro_edf_{axis}`` (equivalent degrees
    of freedom), and the same for ``accel_..._ug`` [micro-g]; ``{sensor}_bias_instability_tau_
    {axis}_s``: tau of the fitted minimum [s]. Floats are written as ``repr`` (JSON keeps every
    digit, so the values read back equal the analysis). An axis analysed attitude by attitude
    ends at its longest attitude's taus: its measured series (adev, its band, edf) hold
    ``null`` at the longer taus, its model does not.
    """
    c = allan_curves(analysis)
    a = analysis.allan

    def arr(x: np.ndarray) -> str:  # null: a tau beyond the axis's own (NaN in the analysis)
        return json.dumps([float(v) if math.isfinite(v) else None
                           for v in np.asarray(x, float)])

    out = dict(zip(SCALAR_KEYS, (
        arr(c.taus_s), json.dumps([int(v) for v in a.m]), json.dumps([int(v) for v in a.stride]),
        json.dumps([int(v) for v in a.count]), str(c.n_samples), repr(c.period_s),
        repr(c.max_tau_s)), strict=True))
    for sensor, unit, _scale in ALLAN_UNITS:
        for i, axis in enumerate(AXIS_KEYS):
            for name, field, row, has_unit in _ALLAN_SERIES:
                data = getattr(c, field)[sensor]
                out[_key(sensor, name, axis, unit if has_unit else "")] = arr(
                    data[row][:, i] if row is not None else data[:, i])
            out[_tau_key(sensor, axis)] = repr(
                float(c.bias_instability_tau_s[sensor][i]))
    return out


def allan_curves_from_record(record: Mapping[str, str], archive: str = "archive"
                             ) -> AllanCurves:
    """Parse the ``allan`` record (:func:`allan_record`) of ``archive``.

    Raises:
        ArchiveError: a key is missing or malformed (not a JSON array of finite numbers, one
        per tau), naming the archive, the record and the key.
    """
    f = RecordFields(record, ALLAN_RECORD, archive)

    def floats(key: str, n: int | None, ends_sooner: bool = False) -> np.ndarray:
        text = f.text(key)
        try:
            values = np.asarray([math.nan if v is None and ends_sooner else v
                                 for v in json.loads(text)], dtype=float)
        except (ValueError, TypeError):
            raise ArchiveError(f"{f.where(key)}: expected a JSON array of numbers") from None
        held = np.isfinite(values) if values.ndim == 1 else np.zeros(0, bool)
        tail = ends_sooner and held.any() and not held[int(np.argmin(held)):].any()
        if values.ndim != 1 or (n is not None and len(values) != n) or not (held.all()
                                                                             or tail):
            raise ArchiveError(f"{f.where(key)}: expected {n if n is not None else 'some'} "
                               "finite numbers, one per tau (the measured series: then null "
                               "at the longest taus only)")
        return values

    number = f.number
    taus = floats("taus_s", None)
    n = len(taus)
    band, model, tau_b, edf = {}, {}, {}, {}
    for sensor, unit, _scale in ALLAN_UNITS:
        series = {name: np.stack([floats(_key(sensor, name, a, unit if has_unit else ""), n,
                                         name != "model_adev")
                                  for a in AXIS_KEYS], axis=-1).reshape(n, 3)
                  for name, _field, _row, has_unit in _ALLAN_SERIES}
        band[sensor] = np.stack([series["adev"], series["adev_lo"], series["adev_hi"]], axis=0)
        model[sensor] = series["model_adev"]
        edf[sensor] = series["edf"]
        tau_b[sensor] = np.array([number(_tau_key(sensor, a)) for a in AXIS_KEYS])
    return AllanCurves(taus_s=taus, band=band, model=model, bias_instability_tau_s=tau_b,
                       edf=edf, n_samples=int(number("n_samples")),
                       period_s=number("period_s"), max_tau_s=number("max_tau_s"))


