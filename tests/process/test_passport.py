"""The passport: TOML round trip, bias folding (old + estimate), other fields kept."""

from __future__ import annotations

import datetime as dt
import re
import tomllib

import numpy as np
import pytest

from pipeline.core.errors import PipelineError
from pipeline.process.passport import blank_passport, dumps_passport, fold_gyro_bias, load_passport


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


OPERATOR_PASSPORT = """\
# Passport of FOG unit 0173. Kept with the unit; edited by hand at the test stand.
# Body axes X right, Y forward, Z up.

[unit]
serial = "0173"   # engraved on the case
model = "BINS-TEK"

[gyro]
# deg/h, as the unit applies them
bias_dph = [1.5, -0.25, 3.0]  # set 2025-03 on stand 2
scale_factor_ppm = [12.0, -7.5, 3.25]
misalignment_rad = [
    [0.0, 1.0e-5, -2.0e-5],  # X row
    [3.0e-6, 0.0, 0.0],
    [0.0, 0.0, 0.0],
]

[accelerometer]
bias_ug = [110.0, -40.0, 5.0]
scale_factor_ppm = [0.0, 0.0, 0.0]
misalignment_rad = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]

[vendor]  # the manufacturer's own fields, not read by the pipeline
lot = "A-113"
"""


def _comments(text: str) -> list[str]:
    return [line[line.index("#"):] for line in text.splitlines() if "#" in line]


def _fold(path):
    return fold_gyro_bias(
        load_passport(path), np.array([0.1, -0.2, 0.3]), method="controlled",
        sigma_dph=np.array([0.01, 0.02, 0.03]), date=dt.date(2026, 12, 14),
        source_sha256="ab" * 32, record="unit-0173.bin",
    )


def test_an_operators_comments_and_layout_are_kept(tmp_path):
    path = tmp_path / "0173.toml"
    path.write_text(OPERATOR_PASSPORT, encoding="utf-8")
    text = dumps_passport(_fold(path))
    # every comment, in its order (the one after bias_dph stays beside the new value)
    assert _comments(text) == _comments(OPERATOR_PASSPORT)
    assert "bias_dph = [1.6, -0.45, 3.3]  # set 2025-03 on stand 2" in text
    # what the pipeline does not change is byte for byte the operator's text, up to the one
    # line it changes; its own [calibration] table comes after
    head, _, tail = OPERATOR_PASSPORT.partition("bias_dph = [1.5, -0.25, 3.0]")
    assert text.startswith(head) and tail in text
    assert text.index("[calibration]") > text.index("[vendor]")


def test_the_written_passport_reads_back_with_the_same_numbers(tmp_path):
    path = tmp_path / "0173.toml"
    path.write_text(OPERATOR_PASSPORT, encoding="utf-8")
    new = _fold(path)
    back = tomllib.loads(dumps_passport(new))
    before = tomllib.loads(OPERATOR_PASSPORT)
    # floats are written as their shortest repr: they read back bit for bit
    assert back["gyro"]["bias_dph"] == [1.5 + 0.1, -0.25 - 0.2, 3.0 + 0.3]
    assert back["calibration"]["previous_gyro_bias_dph"] == before["gyro"]["bias_dph"]
    assert back["calibration"]["gyro_bias_estimate_dph"] == [0.1, -0.2, 0.3]
    assert back["calibration"]["gyro_bias_sigma_dph"] == [0.01, 0.02, 0.03]
    assert back["gyro"]["misalignment_rad"] == before["gyro"]["misalignment_rad"]
    for section in ("unit", "accelerometer", "vendor"):
        assert back[section] == before[section]
    assert back == new  # the document and what tomllib reads from its text agree


def test_passport_bytes_are_the_same_on_every_rerun(tmp_path):
    path = tmp_path / "0173.toml"
    path.write_text(OPERATOR_PASSPORT, encoding="utf-8")
    first = dumps_passport(_fold(path))
    assert dumps_passport(_fold(path)) == first
    # and a written passport read back and written again is unchanged
    again = tmp_path / "again.toml"
    again.write_text(first, encoding="utf-8")
    assert dumps_passport(load_passport(again)) == first
    blank = dumps_passport(blank_passport("0173", "BINS-TEK"))
    assert dumps_passport(blank_passport("0173", "BINS-TEK")) == blank


def test_blank_passport_vectors_read_as_rows():
    text = dumps_passport(blank_passport("0173", "BINS-TEK"))
    assert "bias_dph = [0.0, 0.0, 0.0]\n" in text
    assert "misalignment_rad = [\n    [0.0, 0.0, 0.0],\n    [0.0, 0.0, 0.0],\n" in text
