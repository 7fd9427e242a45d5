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
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from pipeline.nav.estimators import BiasEstimate
from pipeline.nav.noise import NoiseAnalysis
from pipeline.nav.thermal import needed_window_s, temperature_sensitivity, warmup_s
from pipeline.units import DEG_PER_RAD, DPH_PER_RADPS, MPS2_PER_UG, S_PER_H, SQRTS_PER_SQRTH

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
        for i, axis in enumerate("xyz"):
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


def thermal_record(dtheta_rad: np.ndarray, temperature_c: np.ndarray, period_s: float,
                   estimates: Mapping[str, BiasEstimate],
                   target_sigma_dph: float | None = None) -> dict[str, str]:
    """Keys of the ``processing`` record for temperature, warm-up and data sufficiency.

    ``gyro_temp_sensitivity_{axis}_dph_per_c`` and ``..._sigma_dph_per_c`` when the swing
    resolves it, else ``temp_sensitivity_note`` ("not resolvable: swing X deg C");
    ``temp_swing_c``; ``warmup_s`` (:func:`pipeline.nav.thermal.warmup_s`); with a target,
    ``sufficiency.target_sigma_dph`` and ``sufficiency.<method>_s``: the window each method
    needs for its worst axis to reach it on this record's noise budget
    (:func:`pipeline.nav.thermal.needed_window_s`; "inf" when its floors stay above).
    """
    ts = temperature_sensitivity(dtheta_rad, temperature_c, period_s)
    out = {"temp_swing_c": repr(float(ts.swing_c)),
           "warmup_s": repr(warmup_s(dtheta_rad, period_s))}
    if ts.resolved:
        for i, axis in enumerate("xyz"):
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
