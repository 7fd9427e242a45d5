"""Spec files: parsing, errors naming file and key, verdicts and margins on known values."""

from __future__ import annotations

import pytest

from pipeline.core.errors import PipelineError
from pipeline.core.spec import Measured, evaluate, load_spec, parse_spec


def test_scalar_limit_applies_to_every_axis_and_list_per_axis() -> None:
    spec = parse_spec({"spec": {"name": "class A", "method": "traditional"},
                       "limits": {"gyro_bias_abs_dph": 2.0, "gyro_arw_dpsh": [0.01, 0.02, 0.03],
                                  "earth_rate_error_dph": 0.5}})
    assert spec.limits["gyro_bias_abs_dph"] == (2.0, 2.0, 2.0)
    assert spec.limits["gyro_arw_dpsh"] == (0.01, 0.02, 0.03)
    assert spec.limits["earth_rate_error_dph"] == (0.5,)
    assert spec.method == "traditional"


def test_verdicts_margins_and_overall() -> None:
    spec = parse_spec({"limits": {"gyro_bias_abs_dph": 1.0, "gyro_bias_instability_dph": 0.05,
                                  "earth_rate_error_dph": 0.5}})
    result = evaluate(spec, {
        # |-1.2| > 1: fails on Y by 0.2; X and Z pass with margins 0.5 and 0.1.
        "gyro_bias_abs_dph": [Measured(0.5), Measured(-1.2), Measured(0.9)],
        # an upper bound under the limit passes, one over it fails (cannot be shown to meet it)
        "gyro_bias_instability_dph": [Measured(0.01, upper_bound=True),
                                      Measured(0.07, upper_bound=True), None],
        "earth_rate_error_dph": [Measured(-0.3)],
    })
    by = {(r.key, r.axis): r for r in result.rows}
    assert by["gyro_bias_abs_dph", "x"].verdict == "pass"
    assert by["gyro_bias_abs_dph", "x"].margin == pytest.approx(0.5)
    assert by["gyro_bias_abs_dph", "y"].verdict == "fail"
    assert by["gyro_bias_abs_dph", "y"].margin == pytest.approx(-0.2)
    assert by["gyro_bias_abs_dph", "z"].margin == pytest.approx(0.1)
    assert by["gyro_bias_instability_dph", "x"].verdict == "pass"
    assert by["gyro_bias_instability_dph", "y"].verdict == "fail"
    assert by["gyro_bias_instability_dph", "z"].verdict == "not available"
    assert by["gyro_bias_instability_dph", "z"].margin is None
    assert by["earth_rate_error_dph", ""].margin == pytest.approx(0.2)
    assert result.verdict == "FAIL"


def test_missing_value_alone_makes_it_incomplete_not_pass() -> None:
    spec = parse_spec({"limits": {"gyro_rrw_dphpsh": 0.1}})
    assert evaluate(spec, {"gyro_rrw_dphpsh": [None, None, None]}).verdict == "INCOMPLETE"
    assert evaluate(spec, {"gyro_rrw_dphpsh": [Measured(0.05)] * 3}).verdict == "PASS"


@pytest.mark.parametrize("text, expected", [
    ("[limits]\ngyro_bias_dph = 1\n", "unknown key 'gyro_bias_dph'"),
    ("[limits]\ngyro_arw_dpsh = [1, 2]\n", "gyro_arw_dpsh: expected a number or a list of three"),
    ("[limits]\nearth_rate_error_dph = [1, 2, 3]\n", "earth_rate_error_dph: expected a number"),
    ("[limits]\ngyro_arw_dpsh = -1\n", "expected limits >= 0"),
    ("[limits]\ngyro_arw_dpsh = 'x'\n", "gyro_arw_dpsh"),
    ("[spec]\nmethod = 'best'\n[limits]\ngyro_arw_dpsh = 1\n", "method: expected one of"),
    ("[spec]\nname = 'x'\n", "no [limits] table"),
    ("[limits\n", "not valid TOML"),
])
def test_bad_spec_names_file_and_key(tmp_path, text, expected) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(PipelineError, match="bad.toml") as err:
        load_spec(path)
    assert expected in str(err.value)
    assert err.value.exit_code == 2


def test_example_spec_parses() -> None:
    from pathlib import Path

    spec = load_spec(Path(__file__).parents[2] / "sample_logs" / "unit-spec.example.toml")
    assert spec.limits  # every key of the example is a known one
