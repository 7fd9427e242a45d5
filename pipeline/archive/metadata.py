"""The ``noise`` metadata record: IEEE Std 952 terms of every axis in the units users read.

Exactly these keys (issue 13; users' scripts read them), for each body axis x, y, z
(X right, Y forward, Z up):

    gyro_quantization_{axis}_urad       Q  [urad]
    gyro_arw_{axis}_dpsh                N  [deg/sqrt(h)]
    gyro_bias_instability_{axis}_dph    B  [deg/h]
    gyro_rrw_{axis}_dphpsh              K  [deg/h/sqrt(h)]
    gyro_rate_ramp_{axis}_dphph         R  [deg/h/h]
    accel_quantization_{axis}_mps       Q  [m/s]
    accel_vrw_{axis}_mpsph              N  [m/s/sqrt(h)]
    accel_bias_instability_{axis}_ug    B  [micro-g]
    accel_rrw_{axis}_ugpsh              K  [micro-g/sqrt(h)]
    accel_rate_ramp_{axis}_ugph         R  [micro-g/h]

each with ``<key>_lo`` and ``<key>_hi`` (the 68 % interval) and ``<key>_resolved`` ("true", or
"false" when the value is an upper bound and lo is 0), and ``max_tau_s``: the longest tau the
record supports. Values are ``repr`` of floats (metadata records hold strings).

Beside it, the ``allan`` record (:func:`allan_record`) keeps the curves those terms were fitted
to, so the certificate draws them without reading ``/imu/data`` again.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline.core.errors import ArchiveError
from pipeline.core.units import DEG_PER_RAD, DPH_PER_RADPS, MPS2_PER_UG, S_PER_H, SQRTS_PER_SQRTH
from pipeline.core.vocabulary import AXIS_KEYS
from pipeline.nav.thermal import (
    TempSensitivity,
    needed_window_s,
)

if TYPE_CHECKING:  # types only: the certificate reads these records without loading the
    # analysis (scipy, numba: about 2 s of imports on this machine)
    from pipeline.nav.estimators import BiasEstimate
    from pipeline.nav.noise import NoiseAnalysis

#: (sensor, term, key stem, unit suffix, factor from SI to the key's unit).
FIELDS: tuple[tuple[str, str, str, str, float], ...] = (
    ("gyro", "quantization", "gyro_quantization", "urad", 1e6),
    ("gyro", "white", "gyro_arw", "dpsh", DEG_PER_RAD * SQRTS_PER_SQRTH),
    ("gyro", "bias_instability", "gyro_bias_instability", "dph", DPH_PER_RADPS),
    ("gyro", "rate_random_walk", "gyro_rrw", "dphpsh", DPH_PER_RADPS * SQRTS_PER_SQRTH),
    ("gyro", "rate_ramp", "gyro_rate_ramp", "dphph", DPH_PER_RADPS * S_PER_H),
    ("accel", "quantization", "accel_quantization", "mps", 1.0),
    ("accel", "white", "accel_vrw", "mpsph", SQRTS_PER_SQRTH),
    ("accel", "bias_instability", "accel_bias_instability", "ug", 1.0 / MPS2_PER_UG),
    ("accel", "rate_random_walk", "accel_rrw", "ugpsh", SQRTS_PER_SQRTH / MPS2_PER_UG),
    ("accel", "rate_ramp", "accel_rate_ramp", "ugph", S_PER_H / MPS2_PER_UG),
)


def noise_key(stem: str, axis: str, unit: str) -> str:
    """``<stem>_<axis>_<unit>``, e.g. gyro_arw_x_dpsh."""
    return f"{stem}_{axis}_{unit}"


def noise_values(analysis: NoiseAnalysis) -> dict[str, float | bool]:
    """The record's keys with numbers (and bools for ``_resolved``): what ``--json`` prints."""
    out: dict[str, float | bool] = {}
    for sensor, term, stem, unit, factor in FIELDS:
        for i, axis in enumerate(AXIS_KEYS):
            t = analysis.axes(sensor)[i].term(term)
            key = noise_key(stem, axis, unit)
            out[key] = float(t.value) * factor
            out[f"{key}_lo"] = float(t.lo) * factor
            out[f"{key}_hi"] = float(t.hi) * factor
            out[f"{key}_resolved"] = bool(t.resolved)
    out["max_tau_s"] = float(analysis.max_tau_s)
    return out


def noise_record(analysis: NoiseAnalysis) -> dict[str, str]:
    """The ``noise`` metadata record (module docstring): the same keys as
    :func:`noise_values`, as strings."""
    return {k: ("true" if v else "false") if isinstance(v, bool) else repr(float(v))
            for k, v in noise_values(analysis).items()}


def noise_values_from_record(record: dict[str, str]) -> dict[str, float | bool]:
    """Parse a ``noise`` metadata record back into :func:`noise_values` form (the keys it
    holds; "true"/"false" to bool, numbers to float)."""
    out: dict[str, float | bool] = {}
    for k, v in record.items():
        out[k] = (v == "true") if k.endswith("_resolved") else float(v)
    return out


# --- the ``allan`` record: the curves behind the terms -----------------------------------------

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


def allan_record(analysis: NoiseAnalysis) -> dict[str, str]:
    """The ``allan`` metadata record of ``analysis`` (the one the ``noise`` record is fitted on).

    Keys: ``taus_s``, ``m`` (cluster sizes), ``stride``, ``count`` (positions summed): JSON
    arrays over the octave taus; ``n_samples``, ``period_s``, ``max_tau_s``; and for each
    sensor and body axis x, y, z, JSON arrays over the same taus: ``gyro_adev_{axis}_dph``
    with ``gyro_adev_lo_{axis}_dph`` and ``gyro_adev_hi_{axis}_dph`` (its 68 % interval),
    ``gyro_model_adev_{axis}_dph`` (the fitted model), ``gyro_edf_{axis}`` (equivalent degrees
    of freedom), and the same for ``accel_..._ug`` [micro-g]; ``{sensor}_bias_instability_tau_
    {axis}_s``: tau of the fitted minimum [s]. Floats are written as ``repr`` (JSON keeps every
    digit, so the values read back equal the analysis).
    """
    c = allan_curves(analysis)
    a = analysis.allan

    def arr(x: np.ndarray) -> str:
        return json.dumps([float(v) for v in np.asarray(x, float)])

    out = {"taus_s": arr(c.taus_s),
           "m": json.dumps([int(v) for v in a.m]),
           "stride": json.dumps([int(v) for v in a.stride]),
           "count": json.dumps([int(v) for v in a.count]),
           "n_samples": str(c.n_samples), "period_s": repr(c.period_s),
           "max_tau_s": repr(c.max_tau_s)}
    for sensor, unit, _scale in ALLAN_UNITS:
        for i, axis in enumerate(AXIS_KEYS):
            for name, field, row, has_unit in _ALLAN_SERIES:
                data = getattr(c, field)[sensor]
                out[_key(sensor, name, axis, unit if has_unit else "")] = arr(
                    data[row][:, i] if row is not None else data[:, i])
            out[f"{sensor}_bias_instability_tau_{axis}_s"] = repr(
                float(c.bias_instability_tau_s[sensor][i]))
    return out


def allan_curves_from_record(record: Mapping[str, str], where: str = "allan record"
                             ) -> AllanCurves:
    """Parse an ``allan`` record (:func:`allan_record`); ArchiveError naming the key that is
    missing or malformed (not a JSON array of finite numbers, one per tau)."""

    def floats(key: str, n: int | None) -> np.ndarray:
        try:
            values = np.asarray(json.loads(record[key]), dtype=float)
        except KeyError:
            raise ArchiveError(f"{where}: no key {key!r}") from None
        except (ValueError, TypeError):
            raise ArchiveError(f"{where}: {key}: expected a JSON array of numbers") from None
        if values.ndim != 1 or (n is not None and len(values) != n) or not np.isfinite(
                values).all():
            raise ArchiveError(f"{where}: {key}: expected {n if n is not None else 'some'} "
                               "finite numbers, one per tau")
        return values

    def number(key: str) -> float:
        try:
            value = float(record[key])
        except KeyError:
            raise ArchiveError(f"{where}: no key {key!r}") from None
        except ValueError:
            raise ArchiveError(f"{where}: {key}: expected a number, got "
                               f"{record[key]!r}") from None
        if not math.isfinite(value):
            raise ArchiveError(f"{where}: {key}: expected a finite number")
        return value

    taus = floats("taus_s", None)
    n = len(taus)
    band, model, tau_b, edf = {}, {}, {}, {}
    for sensor, unit, _scale in ALLAN_UNITS:
        series = {name: np.stack([floats(_key(sensor, name, a, unit if has_unit else ""), n)
                                  for a in AXIS_KEYS], axis=-1).reshape(n, 3)
                  for name, _field, _row, has_unit in _ALLAN_SERIES}
        band[sensor] = np.stack([series["adev"], series["adev_lo"], series["adev_hi"]], axis=0)
        model[sensor] = series["model_adev"]
        edf[sensor] = series["edf"]
        tau_b[sensor] = np.array([number(f"{sensor}_bias_instability_tau_{a}_s")
                                  for a in AXIS_KEYS])
    return AllanCurves(taus_s=taus, band=band, model=model, bias_instability_tau_s=tau_b,
                       edf=edf, n_samples=int(number("n_samples")),
                       period_s=number("period_s"), max_tau_s=number("max_tau_s"))


def thermal_keys(ts: TempSensitivity, warmup: float, estimates: Mapping[str, BiasEstimate],
                 target_sigma_dph: float | None = None) -> dict[str, str]:
    """Keys of the ``processing`` record for temperature, warm-up and data sufficiency, from
    the record's temperature sensitivity and warm-up time [s]
    (:class:`pipeline.nav.thermal.ThermalSums` of a record read block by block).

    ``gyro_temp_sensitivity_{axis}_dph_per_c`` and ``..._sigma_dph_per_c`` when the swing
    resolves it, else ``temp_sensitivity_note`` ("not resolvable: swing X deg C");
    ``temp_swing_c``; ``warmup_s`` (:func:`pipeline.nav.thermal.warmup_s`); with a target,
    ``sufficiency.target_sigma_dph`` and ``sufficiency.<method>_s``: the window each method
    needs for its worst axis to reach it on this record's noise budget
    (:func:`pipeline.nav.thermal.needed_window_s`; "inf" when its floors stay above).
    """
    out = {"temp_swing_c": repr(float(ts.swing_c)),
           "warmup_s": repr(warmup)}
    if ts.resolved:
        for i, axis in enumerate(AXIS_KEYS):
            out[f"gyro_temp_sensitivity_{axis}_dph_per_c"] = repr(float(ts.dph_per_c[i]))
            out[f"gyro_temp_sensitivity_{axis}_sigma_dph_per_c"] = repr(
                float(ts.sigma_dph_per_c[i]))
    else:
        out["temp_sensitivity_note"] = ts.note
    if target_sigma_dph is not None:
        out["sufficiency.target_sigma_dph"] = repr(float(target_sigma_dph))
        for m, est in estimates.items():
            terms = est.details.get("sigma_terms_dph", {})
            w0 = float(est.window_end_s - est.window_start_s)
            need = 0.0
            for i in range(3):
                white = float(terms.get("white", est.sigma_dph)[i])
                rrw = float(terms.get("rate_random_walk", [0.0] * 3)[i])
                flat = math.sqrt(sum(float(terms.get(k, [0.0] * 3)[i]) ** 2 for k in
                                     ("bias_instability", "heading_reference", "levelling")))
                need = max(need, needed_window_s(target_sigma_dph, w0, white, rrw, flat))
            out[f"sufficiency.{m}_s"] = repr(need)
    return out
