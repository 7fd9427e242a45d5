"""Each metadata record written and read back (value -> string map -> value), with the exact
strings the archive holds, and one clear error for a bad value."""

from __future__ import annotations

import dataclasses
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.archive.metadata.allan import (
    ALLAN_UNITS,
    AllanCurves,
    allan_curves_from_record,
    allan_keys,
)
from pipeline.archive.metadata.fields import RecordFields
from pipeline.archive.metadata.gyro_bias import GyroBiasRecord
from pipeline.archive.metadata.noise import FIELDS, NoiseRecord, NoiseTerm, noise_key
from pipeline.archive.metadata.processing import (
    BEFORE,
    DOTTED_PREFIXES,
    EARTH_RATE_CHECK,
    KEYS,
    ProcessingRecord,
    ProcessingSettings,
    ProcessingSpan,
    ProcessingView,
    ThermalRecord,
    processing_record,
    sigma_budget_record,
    sigma_dominant_key,
    thermal_keys,
)
from pipeline.archive.metadata.truth import TruthRecord
from pipeline.core.errors import ArchiveError
from pipeline.core.vocabulary import AXIS_KEYS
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
    assert tuple(_allan_record()) == allan_keys()  # the key table is the record's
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


def _direct_record(notes: list[str], sources: dict[str, str]) -> dict[str, str]:
    """The ``processing`` record of a direct estimate over 30..600 s, without thermal keys."""
    site = SimpleNamespace(latitude_deg=55.75, longitude_deg=37.6, height_m=150.0,
                           heading_ref_deg=12.5, heading_ref_sigma_deg=0.1)
    return processing_record(
        _calibration(), {"direct": _estimate((30.0, 600.0))},
        ProcessingSettings("auto", 30.0, None, 3, "fill"),
        ProcessingSpan(0, 60000, 0, 0.97, 0.0, 2), site, notes, sources, "pipeline 0.0")


def test_processing_record_writes_its_keys_and_reads_back() -> None:
    record = _direct_record(["a note"], {"latitude_deg": "dump header"})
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


def _traditional() -> SimpleNamespace:
    """An estimate whose window does not fall on hundredths and that has a fit epoch."""
    est = _estimate((60.004, 899.996))
    est.details = {**est.details, "epoch_s": 12.5}
    return est


def test_processing_record_round_trips_exactly_both_ways() -> None:
    site = SimpleNamespace(latitude_deg=55.7558, longitude_deg=37.6173, height_m=156.0,
                           heading_ref_deg=0.0, heading_ref_sigma_deg=0.05)
    estimates = {"direct": _estimate((30.0, 600.0)), "traditional": _traditional()}
    # K3 = 0: the heading time constant is infinite, written "inf" and read back as such.
    cal = _calibration()
    cal.gains = LoopGains(0.4, 0.0041, 0.0)
    value = ProcessingRecord.of_calibration(
        cal, estimates, ProcessingSettings("given", 60.0, 60.0, 3, "fill", 50.0),
        ProcessingSpan(10, 90000, 7, 0.98, 12.0, 1, (3.0, 40.0, 0.5, 1.0)), site,
        ["a note", "another"], {"latitude_deg": "session file"}, "pipeline 0.0")
    # 1 s of target would need an infinite window on this budget's floors: "inf" too.
    ts = TempSensitivity(np.zeros(3), np.zeros(3), False, 0.4, "not resolvable: swing 0.4 deg C")
    value = dataclasses.replace(value, thermal=ThermalRecord.of_sensitivity(
        ts, 120.0, estimates, 1e-9))
    record = value.to_record()
    # What process writes, byte for byte: the same function builds the written record.
    written = processing_record(cal, estimates, ProcessingSettings("given", 60.0, 60.0, 3, "fill",
                                                                    50.0),
                                ProcessingSpan(10, 90000, 7, 0.98, 12.0, 1, (3.0, 40.0, 0.5, 1.0)),
                                site, ["a note", "another"], {"latitude_deg": "session file"},
                                "pipeline 0.0")
    written.update(thermal_keys(ts, 120.0, estimates, 1e-9))
    assert list(record.items()) == list(written.items())
    # Every key is in the record's key table or one of its dotted families.
    assert all(k in KEYS or k.partition(".")[0] in DOTTED_PREFIXES for k in record)
    assert record["tau_s"] == "inf" and record["control_s"] == "60.0"
    assert record["window.traditional"] == "60.00..900.00"
    assert record["sufficiency.direct_s"] == "inf"
    # Record -> value -> record keeps every key, value and the order.
    back = ProcessingRecord.from_record(record, "u.mcap")
    assert list(back.to_record().items()) == list(record.items())
    # Value -> record -> value: equal once the window is the 2-decimal one the record holds.
    assert back.methods["traditional"].window_s == (60.0, 900.0)
    assert back.methods["traditional"].epoch_s == 12.5
    assert back.methods["direct"].dominant == ("white", "white", "bias_instability")
    assert ProcessingRecord.from_record(back.to_record()) == back
    assert back.gains.tau_s == math.inf and back.settings.control_s == 60.0


def test_processing_record_refuses_what_it_does_not_hold() -> None:
    record = _direct_record([], {})
    value = ProcessingRecord.from_record(record)
    assert value.settings.control_s is None and value.thermal is None
    assert list(value.to_record().items()) == list(record.items())
    with pytest.raises(ArchiveError, match=r"u\.mcap: metadata record 'processing': key "
                                           r"'window\.direct': expected a window 'a\.\.b'"):
        ProcessingRecord.from_record({**record, "window.direct": "30..later"}, "u.mcap")
    with pytest.raises(ArchiveError, match="key 'colour.direct': not a key of this record"):
        ProcessingRecord.from_record({**record, "colour.direct": "green"})
    with pytest.raises(ArchiveError, match="key 'notes': expected a JSON list of texts"):
        ProcessingRecord.from_record({**record, "notes": "[1]"})


def test_truth_record_round_trip_and_the_true_bias() -> None:
    # Shaped as the simulator's truth file: nested objects, 3-vectors, other lists, scalars.
    truth = {"seed": 7, "gyro_bias_dph": [1.0, -0.8, 1.2],
             "effective_gyro_bias_dph": [1.0000000000000002, -0.8, 1.2],
             "noise_terms": {"gyro": {"arw_dpsh": 0.005}}, "injected_faults": [{"kind": "crc"}],
             "fault_spec": None, "temperature_drift": False}
    value = TruthRecord.of_truth(truth)
    record = value.to_record()
    assert record == {"seed": "7", "gyro_bias_dph.x": "1.0", "gyro_bias_dph.y": "-0.8",
                      "gyro_bias_dph.z": "1.2", "effective_gyro_bias_dph.x": "1.0000000000000002",
                      "effective_gyro_bias_dph.y": "-0.8", "effective_gyro_bias_dph.z": "1.2",
                      "noise_terms.gyro.arw_dpsh": "0.005",
                      "injected_faults": '[{"kind": "crc"}]', "fault_spec": "null",
                      "temperature_drift": "false"}
    back = TruthRecord.from_record(record)
    assert back == value and list(back.to_record().items()) == list(record.items())
    # Every digit comes back: the effective bias is the one a static method is scored on.
    assert back.effective_gyro_bias_dph == (1.0000000000000002, -0.8, 1.2)
    assert back.bias_dph == back.effective_gyro_bias_dph
    assert back.gyro_bias_dph == (1.0, -0.8, 1.2)
    # Without the effective bias the constant one is compared; a damaged one reads as absent.
    constant = TruthRecord.from_record({k: v for k, v in record.items()
                                        if not k.startswith("effective")})
    assert constant.bias_dph == (1.0, -0.8, 1.2)
    assert TruthRecord.from_record({**record, "effective_gyro_bias_dph.y": "n/a"}).bias_dph is None
