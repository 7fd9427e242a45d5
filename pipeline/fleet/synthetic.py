"""A synthetic fleet table with known truth, for the analytics tests, the benchmark and the
example page: many serials, each powered up several times over some days.

Per serial and body axis a true bias b_s ~ N(0, ``fleet_spread_dph``); session k of that
serial at time t_k [days] measures b_s + drift_s t_k + e_turn_on + e_meas, with
e_turn_on ~ N(0, ``turn_on_dph``) (the real turn-on-to-turn-on change) and e_meas ~ N(0, sigma)
(what the session's own 1 sigma says). Every method gets its own sigma (:data:`SIGMA_DPH`).
"""

from __future__ import annotations

import datetime as dt

import numpy as np
import polars as pl

from pipeline import __version__
from pipeline.core.vocabulary import AXIS_KEYS
from pipeline.fleet.table import FAULT_COUNTERS, METHODS, START_DTYPE, base_schema

#: 1 sigma of each method's estimate in the synthetic sessions [deg/h].
SIGMA_DPH = {"controlled": 0.10, "traditional": 0.03, "direct": 0.08}
START = dt.datetime(2026, 11, 2, 8, 0, tzinfo=dt.UTC)


def synthetic_fleet(
    n_serials: int,
    sessions: int,
    *,
    seed: int = 1,
    days: float = 30.0,
    fleet_spread_dph: float = 0.5,
    turn_on_dph: np.ndarray | float = 0.0,
    drift_dph_per_day: np.ndarray | float = 0.0,
    arw_dpsh: float = 0.01,
) -> pl.DataFrame:
    """A fleet table of ``n_serials`` x ``sessions`` ok rows, sessions spread evenly over
    ``days`` (``turn_on_dph`` and ``drift_dph_per_day``: one value, or one per serial)."""
    rng = np.random.default_rng(seed)
    n = n_serials * sessions
    serial_idx = np.repeat(np.arange(n_serials), sessions)
    t_days = np.tile(np.linspace(0.0, days, sessions), n_serials)
    turn_on = np.broadcast_to(np.asarray(turn_on_dph, float), (n_serials,))[serial_idx]
    drift = np.broadcast_to(np.asarray(drift_dph_per_day, float), (n_serials,))[serial_idx]
    true = rng.normal(0.0, fleet_spread_dph, (n_serials, 3))[serial_idx]
    cols: dict[str, object] = {
        "input": [f"dumps/u{i}.bin" for i in range(n)],
        "sha256": [f"{i:064x}" for i in range(n)],
        "status": ["ok"] * n,
        "serial": [f"SN-{s:05d}" for s in serial_idx],
        "unit": ["SIM-FOG"] * n,
        "site": ["synthetic"] * n,
        "start_utc": pl.Series(
            [START + dt.timedelta(days=float(t)) for t in t_days], dtype=START_DTYPE),
        "duration_s": np.full(n, 900.0),
        "temperature_mean_c": rng.normal(34.0, 0.3, n),
    }
    session_err = rng.normal(0.0, 1.0, (n, 3)) * turn_on[:, None] + drift[:, None] * t_days[:, None]
    for m in METHODS:
        meas = true + session_err + rng.normal(0.0, SIGMA_DPH[m], (n, 3))
        for i, a in enumerate(AXIS_KEYS):
            cols[f"{m}_{a}_dph"] = meas[:, i]
            cols[f"{m}_sigma_{a}_dph"] = np.full(n, SIGMA_DPH[m])
    for c in (*FAULT_COUNTERS, "faults"):
        cols[c] = np.zeros(n, dtype=np.int64)
    cols["passport_method"] = ["traditional"] * n
    cols["software_version"] = [__version__] * n
    for a in AXIS_KEYS:
        cols[f"gyro_arw_{a}_dpsh"] = arw_dpsh * rng.lognormal(0.0, 0.1, n)
    frame = pl.DataFrame(cols)
    schema = base_schema()
    return frame.select(
        [(pl.col(c) if c in frame.columns else pl.lit(None)).cast(t).alias(c)
         for c, t in schema.items()]
        + [f"gyro_arw_{a}_dpsh" for a in AXIS_KEYS]
    )


def example_fleet() -> pl.DataFrame:
    """The fleet of docs/fleet.png: 40 serials x 8 sessions over 30 days; SN-00004 and
    SN-00009 with a turn-on spread 10x the traditional 1 sigma, SN-00012 drifting
    0.01 deg/h per day, SN-00020 with three times the fleet's angle random walk on X."""
    turn_on = np.zeros(40)
    turn_on[[4, 9]] = 0.3
    drift = np.zeros(40)
    drift[12] = 0.01
    table = synthetic_fleet(40, 8, seed=12, turn_on_dph=turn_on, drift_dph_per_day=drift)
    return table.with_columns(
        pl.when(pl.col("serial") == "SN-00020").then(pl.col("gyro_arw_x_dpsh") * 3)
        .otherwise(pl.col("gyro_arw_x_dpsh")))


if __name__ == "__main__":  # python -m pipeline.fleet.synthetic OUT.parquet
    import sys

    example_fleet().write_parquet(sys.argv[1])
