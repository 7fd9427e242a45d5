"""Fleet analytics against synthetic fleets with known truth (pipeline.fleet.synthetic): the
repeatability interval covers the true turn-on spread as often as it says, the chi-square
scatter test flags at its false-alarm rate and finds real turn-on scatter, the drift slope
agrees with numpy's weighted polyfit and its 1 sigma is honest, robust outliers find planted
ones, and the vectorised spec verdicts equal the certificate's own evaluate() row by row."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest
from scipy.stats import chi2

from pipeline.core.spec import Measured, evaluate, parse_spec
from pipeline.fleet.analytics import FLAG_P, analyse, repeatability, spec_verdicts
from pipeline.fleet.synthetic import SIGMA_DPH, synthetic_fleet


def _binomial_band(p: float, n: int) -> float:
    """4 sigma of a binomial fraction: a chance failure of 6e-5 per assertion."""
    return 4.0 * math.sqrt(p * (1.0 - p) / n)


def test_repeatability_interval_covers_the_true_spread_at_its_confidence() -> None:
    # 2000 serials x 8 sessions, true scatter per session sqrt(turn_on^2 + sigma^2).
    turn_on = 0.05
    rep = repeatability(synthetic_fleet(2000, 8, seed=5, turn_on_dph=turn_on))
    rep = rep.filter(pl.col("method") == "traditional")
    true_std = math.hypot(turn_on, SIGMA_DPH["traditional"])
    covered = ((rep["std_lo_dph"] <= true_std) & (true_std <= rep["std_hi_dph"])).mean()
    assert abs(covered - 0.95) < _binomial_band(0.95, rep.height)
    # The std is numpy's sample std of the sessions of that serial and axis.
    table = synthetic_fleet(3, 8, seed=5, turn_on_dph=turn_on)
    one = table.filter(pl.col("serial") == "SN-00001")["traditional_y_dph"].to_numpy()
    row = repeatability(table).filter((pl.col("serial") == "SN-00001")
                                      & (pl.col("method") == "traditional")
                                      & (pl.col("axis") == "y"))
    assert row["std_dph"].item() == pytest.approx(np.std(one, ddof=1), rel=1e-12)
    assert row["n"].item() == 8


def test_scatter_test_false_alarm_rate_and_power() -> None:
    # Sessions that scatter exactly as their 1 sigma: flagged at the test's rate FLAG_P.
    rep = repeatability(synthetic_fleet(3000, 6, seed=6))
    assert abs(rep["flagged"].mean() - FLAG_P) < _binomial_band(FLAG_P, rep.height)
    # A turn-on spread of 3 times the traditional sigma: the statistic is (1 + 9) chi2_5, so
    # the test's power is P(chi2_5 > chi2_5(1 - FLAG_P) / 10) = 0.91.
    rep = repeatability(synthetic_fleet(600, 6, seed=7, turn_on_dph=0.09))
    trad = rep.filter(pl.col("method") == "traditional")
    power = chi2.sf(chi2.isf(FLAG_P, 5) / 10.0, 5)
    assert abs(trad["flagged"].mean() - power) < _binomial_band(power, trad.height)


def test_drift_matches_weighted_polyfit_and_its_sigma_is_honest() -> None:
    drift = 0.004  # deg/h per day over 30 days: 0.12 deg/h, 4x the traditional sigma
    table = synthetic_fleet(1500, 10, seed=8, drift_dph_per_day=drift)
    rep = repeatability(table).filter(pl.col("method") == "traditional")
    pulls = ((rep["drift_dph_per_day"] - drift) / rep["drift_sigma_dph_per_day"]).to_numpy()
    # Pulls of an honest 1 sigma have unit spread; with the Birge scaling (>= 1) never less
    # than about 1 - 4/sqrt(2 n), and the mean of 4500 pulls is 0 within 4/sqrt(4500).
    assert abs(np.mean(pulls)) < 4 / math.sqrt(pulls.size)
    assert 0.9 < np.std(pulls) < 1.1
    # One serial against numpy: polyfit with weights 1/sigma (numpy squares them).
    one = table.filter(pl.col("serial") == "SN-00007").sort("start_utc")
    t_days = (one["start_utc"] - one["start_utc"].min()).dt.total_seconds().to_numpy() / 86400
    slope = np.polyfit(t_days, one["traditional_z_dph"].to_numpy(), 1,
                       w=1 / one["traditional_sigma_z_dph"].to_numpy())[0]
    got = rep.filter((pl.col("serial") == "SN-00007") & (pl.col("axis") == "z"))
    assert got["drift_dph_per_day"].item() == pytest.approx(slope, rel=1e-9)
    # Sessions within one day give no drift.
    short = repeatability(synthetic_fleet(5, 5, seed=9, days=0.5))
    assert short["drift_dph_per_day"].is_null().all()


def test_robust_outliers_find_the_planted_units() -> None:
    table = synthetic_fleet(200, 3, seed=10, fleet_spread_dph=0.1)
    # Two units with a bias 1.5 deg/h off on Y (15 fleet sigmas) in every method.
    planted = ["SN-00017", "SN-00123"]
    off = pl.col("serial").is_in(planted)
    table = table.with_columns([
        pl.when(off).then(pl.col(f"{m}_y_dph") + 1.5).otherwise(pl.col(f"{m}_y_dph"))
        for m in SIGMA_DPH
    ])
    result = analyse(table)
    found = result.outliers.filter(pl.col("quantity").str.ends_with("_y_dph"))
    big = found.filter(pl.col("robust_z").abs() > 10)
    assert sorted(big["serial"].unique()) == planted and big.height == 3 * len(planted)
    # The other serials' values are normal: |z| > 3.5 by chance, 4.7e-4 each, for about 1 of
    # the 200 x 12 values (the heavier tails of a MAD-scaled z make it a few).
    assert result.outliers.height - big.height <= 6


SPEC = {
    "spec": {"name": "test", "method": "auto"},
    "limits": {"gyro_bias_abs_dph": [0.8, 0.8, 1.0], "gyro_bias_sigma_dph": 0.05,
               "gyro_arw_dpsh": 0.0105, "earth_rate_error_dph": 0.5},
}


def test_spec_verdicts_equal_the_certificate_evaluate_row_by_row() -> None:
    table = synthetic_fleet(40, 3, seed=11)
    spec = parse_spec(SPEC)
    got = spec_verdicts(table, spec)
    for row, verdict in zip(table.iter_rows(named=True), got["verdict"], strict=True):
        m = row["passport_method"]
        measured = {
            "gyro_bias_abs_dph": [Measured(row[f"{m}_{a}_dph"]) for a in "xyz"],
            "gyro_bias_sigma_dph": [Measured(row[f"{m}_sigma_{a}_dph"]) for a in "xyz"],
            "gyro_arw_dpsh": [Measured(row[f"gyro_arw_{a}_dpsh"]) for a in "xyz"],
            "earth_rate_error_dph": [None],  # not in a fleet table
        }
        assert verdict == evaluate(spec, measured).verdict
    counts = analyse(table, spec).spec_counts
    assert sum(counts.values()) == table.height
    assert counts["FAIL"] > 0  # biases spread 0.5 deg/h against a 0.8 limit: some fail
