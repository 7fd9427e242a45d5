"""The fleet's error-model columns of an ``error_model`` record written before the quadratic
term's keys: the 24 coefficients as the record holds them, the quadratic term empty (None),
never a failure of the row."""

from __future__ import annotations

from pipeline.archive.metadata.error_model import (
    ErrorModelRecord,
    coefficient_keys,
    nuisance_keys,
)
from pipeline.fleet.table import error_model_terms


def test_a_record_without_the_quadratic_keys_gives_empty_quadratic_columns() -> None:
    n = len(coefficient_keys())
    values = tuple(float(i) for i in range(n))
    older = ErrorModelRecord(values, (0.5,) * n, (True,) * n, "gauge", ((0.0, 5.0),), (), (),
                             (), 1.0, 3)
    record = older.to_record()
    assert not any(k.startswith("accel_quadratic") for k in record)
    terms = error_model_terms(record)
    for key, value in zip(coefficient_keys(), values, strict=True):
        assert terms[key] == value and terms[f"{key}_sigma"] == 0.5
    for key in nuisance_keys():
        assert terms[key] is None and terms[f"{key}_sigma"] is None
