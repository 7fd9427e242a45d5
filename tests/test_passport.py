"""The passport: TOML round trip, bias folding (old + estimate), other fields kept."""

from __future__ import annotations

import datetime as dt
import re
import tomllib

import numpy as np
import pytest

from pipeline.errors import PipelineError
from pipeline.passport import blank_passport, dumps_passport, fold_gyro_bias, load_passport


def test_fold_adds_estimate_and_keeps_every_other_field(tmp_path):
    passport = blank_passport("0173", "BINS-TEK")
    passport["gyro"]["bias_dph"] = [1.5, -0.25, 3.0]
    passport["gyro"]["scale_factor_ppm"] = [12.0, -7.5, 3.25]
    passport["accelerometer"]["bias_ug"] = [110.0, -40.0, 5.0]
    passport["vendor"] = {"note": 'line "quoted" \\ back', "nested": {"k": [1, 2, 3]}}
    path = tmp_path / "in.toml"
    path.write_text(dumps_passport(passport), encoding="utf-8")

    loaded = load_passport(path)
    assert loaded == passport
    new = fold_gyro_bias(
        loaded, np.array([0.1, -0.2, 0.3]), method="controlled", date=dt.date(2026, 12, 14),
        sigma_dph=np.array([0.01, 0.02, 0.03]),
    )
    assert new["calibration"]["gyro_bias_estimate_dph"] == [0.1, -0.2, 0.3]
    assert new["calibration"]["gyro_bias_sigma_dph"] == [0.01, 0.02, 0.03]
    # The dump is compensated by the old passport: the new bias is the old plus the estimate.
    np.testing.assert_allclose(new["gyro"]["bias_dph"], [1.6, -0.45, 3.3], rtol=0, atol=1e-12)
    assert new["calibration"]["previous_gyro_bias_dph"] == [1.5, -0.25, 3.0]
    assert new["calibration"]["method"] == "controlled"
    assert new["calibration"]["date"] == "2026-12-14"
    for section in ("unit", "accelerometer", "vendor"):
        assert new[section] == passport[section]
    assert new["gyro"]["scale_factor_ppm"] == passport["gyro"]["scale_factor_ppm"]
    assert tomllib.loads(dumps_passport(new)) == new
    # The input passport object is not modified.
    assert loaded["gyro"]["bias_dph"] == [1.5, -0.25, 3.0]


@pytest.mark.parametrize(
    "text, expected",
    [
        ("not toml [", "not a valid TOML passport"),
        ("[unit]\nserial = '1'\n", "lacks [gyro] bias_dph"),
        ("[gyro]\nbias_dph = [1, 2]\n", "expected three numbers"),
        ("[gyro]\nbias_dph = ['a', 2, 3]\n", "expected three numbers"),
    ],
)
def test_bad_passport_is_a_clear_error(tmp_path, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(PipelineError, match=re.escape(expected)):
        load_passport(path)
