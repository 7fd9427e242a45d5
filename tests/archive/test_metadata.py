"""Each metadata record written and read back (value -> string map -> value), with the exact
strings the archive holds, and one clear error for a bad value."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.archive.metadata.allan import (
    ALLAN_UNITS,
    AllanCurves,
    allan_curves_from_record,
)
from pipeline.archive.metadata.fields import RecordFields
from pipeline.archive.metadata.gyro_bias import GyroBiasRecord
from pipeline.archive.metadata.noise import FIELDS, NoiseRecord, NoiseTerm, noise_key
from pipeline.archive.metadata.processing import (
    BEFORE,
    EARTH_RATE_CHECK,
    ProcessingSettings,
    ProcessingSpan,
    ProcessingView,
    processing_record,
    sigma_budget_record,
    thermal_keys,
)
from pipeline.core.errors import ArchiveError
from pipeline.core.vocabulary import AXIS_KEYS, sigma_dominant_key
from pipeline.nav.gains import LoopGains
from pipeline.nav.thermal import TempSensitivity


def test_the_number_reader_names_archive_record_and_key() -> None:
    f = RecordFields({"a_s": "1.5", "b_s": "x", "c_s": "nan", "flag": "yes"}, "rec", "u.mcap")
    assert f.number("a_s") == 1.5
    with pytest.raises(ArchiveError, match=r"u\.mcap: metadata record 'rec': key 'b_s': "
                                           r"expected a number, got 'x'"):
        f.number("b_s")
    with pytest.raises(ArchiveError, match="key 'c_s': expected a finite number"):
        f.number("c_s")
    with pytest.raises(ArchiveError, match="key 'd_s' missing"):
        f.number("d_s")
    with pytest.raises(ArchiveError, match="key 'flag': expected true or false"):
        f.flag("flag")
    assert f.number_or_none("b_s") is None and f.number_or_none("d_s") is None


def test_gyro_bias_record_round_trip_and_exact_strings() -> None:
    value = GyroBiasRecord((0.1, -0.25, 1e-7), (0.01, 0.02, 0.03), 30.0, 600.5)
    record = value.to_record()
    assert list(record) == ["x_dph", "y_dph", "z_dph", "sigma_x_dph", "sigma_y_dph",
                            "sigma_z_dph", "window_start_s", "window_end_s"]
    assert record["z_dph"] == repr(1e-7) and record["window_end_s"] == "600.5"
    assert GyroBiasRecord.from_record(record, "direct") == value
    est = SimpleNamespace(bias_dph=np.array([0.1, -0.25, 1e-7]),
                          sigma_dph=np.array([0.01, 0.02, 0.03]),
                          window_start_s=30.0, window_end_s=600.5)
    assert GyroBiasRecord.of_estimate(est) == value


def test_gyro_bias_record_bad_value() -> None:
    record = GyroBiasRecord((0.1, 0.2, 0.3), (0.1, 0.1, 0.1), 0.0, 1.0).to_record()
    record["sigma_y_dph"] = "n/a"
    with pytest.raises(ArchiveError, match=r"u\.mcap: metadata record 'gyro_bias\.direct': "
                                           r"key 'sigma_y_dph': expected a number"):
        GyroBiasRecord.from_record(record, "direct", "u.mcap")


def _noise() -> NoiseRecord:
    terms = {}
    for k, (_sensor, _term, stem, unit, _factor) in enumerate(FIELDS):
        for i, axis in enumerate(AXIS_KEYS):
            v = 0.1 * (k + 1) + 0.01 * i
            terms[noise_key(stem, axis, unit)] = NoiseTerm(v, 0.0 if i == 2 else v / 2, v * 2,
                                                           i != 2)
    return NoiseRecord(terms, 1234.5)


def test_noise_record_round_trip_and_exact_strings() -> None:
    value = _noise()
    record = value.to_record()
    assert record["gyro_arw_x_dpsh"] == repr(0.2)
    assert record["gyro_arw_z_dpsh_resolved"] == "false"
    assert record["gyro_arw_x_dpsh_resolved"] == "true"
    assert record["max_tau_s"] == "1234.5"
    assert len(record) == len(FIELDS) * 3 * 4 + 1
    assert NoiseRecord.from_record(record) == value


def test_noise_record_bad_value() -> None:
    record = _noise().to_record()
    record["accel_vrw_y_mpsph_hi"] = "high"
    with pytest.raises(ArchiveError, match="'noise': key 'accel_vrw_y_mpsph_hi': expected a "
                                           "number, got 'high'"):
        NoiseRecord.from_record(record)


def _allan_record(n: int = 4) -> dict[str, str]:
    """An ``allan`` record as :func:`allan_record` writes it (floats as JSON arrays)."""
    taus = [0.01 * 2**k for k in range(n)]
    rec = {"taus_s": json.dumps(taus), "m": json.dumps([2**k for k in range(n)]),
           "stride": json.dumps([1] * n), "count": json.dumps([100] * n),
           "n_samples": "1000", "period_s": "0.01", "max_tau_s": "0.08"}
    for sensor, unit, _scale in ALLAN_UNITS:
        for j, axis in enumerate(AXIS_KEYS):
            for name in ("adev", "adev_lo", "adev_hi", "model_adev"):
                rec[f"{sensor}_{name}_{axis}_{unit}"] = json.dumps([1.0 + j + t for t in taus])
            rec[f"{sensor}_edf_{axis}"] = json.dumps([10.0] * n)
            rec[f"{sensor}_bias_instability_tau_{axis}_s"] = repr(0.04 + j)
    return rec


def test_allan_record_reads_back_and_refuses_a_bad_value() -> None:
    curves = allan_curves_from_record(_allan_record())
    assert isinstance(curves, AllanCurves)
    assert curves.band["gyro"].shape == (3, 4, 3) and curves.n_samples == 1000
    assert curves.bias_instability_tau_s["accel"].tolist() == [0.04, 1.04, 2.04]
    bad = _allan_record()
    bad["accel_bias_instability_tau_y_s"] = "soon"
    with pytest.raises(ArchiveError, match="'allan': key 'accel_bias_instability_tau_y_s': "
                                           "expected a number"):
        allan_curves_from_record(bad, "u.mcap")


def _estimate(window: tuple[float, float]) -> SimpleNamespace:
    return SimpleNamespace(
        bias_dph=np.array([0.1, 0.2, 0.3]), sigma_dph=np.array([0.01, 0.02, 0.03]),
        window_start_s=window[0], window_end_s=window[1],
        details={"sigma_terms_dph": {"white": [0.01, 0.02, 0.03],
                                     "bias_instability": [0.001, 0.002, 0.003]},
                 "sigma_dominant": ["white", "white", "bias_instability"]})


def _calibration() -> SimpleNamespace:
    ver = SimpleNamespace(
        duration_s=600.0,
        before=SimpleNamespace(max_speed_mps=5.0, max_heading_deg=1.0, max_position_m=900.0),
        after={"direct": SimpleNamespace(max_speed_mps=0.5, max_heading_deg=0.1,
                                         max_position_m=90.0)},
        ratio={"direct": SimpleNamespace(speed=10.0, heading=10.0, position=10.0)})
    return SimpleNamespace(
        gains=LoopGains(0.1, 1e-6, 0.01), prediction=SimpleNamespace(total_dph=[0.1, 0.2, 0.3]),
        earth_rate_dph=15.04, latitude_from_gyro_deg=55.75, gravity_from_accel_mps2=9.8155,
        noise=SimpleNamespace(arw_dpsh=[0.001, 0.002, 0.003], vrw_mpsh=[1e-4, 2e-4, 3e-4]),
        verification=ver, verification_other=None)


def test_processing_record_writes_its_keys_and_reads_back() -> None:
    site = SimpleNamespace(latitude_deg=55.75, longitude_deg=37.6, height_m=150.0,
                           heading_ref_deg=12.5, heading_ref_sigma_deg=0.1)
    record = processing_record(
        _calibration(), {"direct": _estimate((30.0, 600.0))},
        ProcessingSettings("auto", 30.0, None, 3, "fill"),
        ProcessingSpan(0, 60000, 0, 0.97, 0.0, 2), site, ["a note"],
        {"latitude_deg": "dump header"}, "pipeline 0.0")
    record.update(thermal_keys(TempSensitivity(np.array([0.01, 0.02, 0.03]),
                                               np.array([0.001, 0.001, 0.001]), True, 4.0, ""),
                               120.0, {"direct": _estimate((30.0, 600.0))}, 0.01))
    assert record["software"] == "pipeline 0.0"
    assert record["k1_per_s"] == "0.1" and record["control_s"] == "all"
    assert record["window.direct"] == "30.00..600.00"
    assert record["source.latitude_deg"] == "dump header"
    assert record["notes"] == '["a note"]'
    assert record["sigma.direct.white_y_dph"] == "0.02"
    assert record["verify.in_sample.direct.max_speed_mps"] == "0.5"
    view = ProcessingView.of(record, "u.mcap")
    assert view.software == "pipeline 0.0"
    assert view.site("latitude_deg") == 55.75
    assert view.notes() == ["a note"]
    assert view.disturbed_blocks() == 2.0
    assert view.check(EARTH_RATE_CHECK) == 15.04
    assert view.verification_maxima(BEFORE) == (5.0, 1.0, 900.0)
    assert view.verification_maxima("direct") == (0.5, 0.1, 90.0)
    assert view.verification_duration_s() == 600.0
    assert view.dominant_terms("direct") == ("white", "white", "bias_instability")
    assert view.warmup_s() == 120.0
    assert view.temp_sensitivity_dph_per_c() == (0.01, 0.02, 0.03)
    assert view.sufficiency_s("direct") is not None
    # A bad value reads as not available (the certificate says so); the strict reader names it.
    record["warmup_s"] = "later"
    assert ProcessingView.of(record).warmup_s() is None
    with pytest.raises(ArchiveError, match="'processing': key 'warmup_s': expected a number"):
        ProcessingView.of(record, "u.mcap").fields.number("warmup_s")


def test_sigma_budget_keys() -> None:
    record = sigma_budget_record("controlled", _estimate((0.0, 1.0)))
    assert record["sigma.controlled.bias_instability_z_dph"] == "0.003"
    assert record[sigma_dominant_key("controlled", "z")] == "bias_instability"
    assert len(record) == 3 * 2 + 3
