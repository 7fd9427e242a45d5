"""Fleet analytics on 100,000 sessions (10,000 serials x 10 sessions over 30 days): the polars
analysis (:func:`pipeline.fleet.analytics.analyse`, with a spec) beside a baseline run in the
same process: the same repeatability, drift and outlier numbers by a plain Python loop over
the rows grouped per serial (no pandas, no polars), the first way one would write it (run on
--baseline-serials serials and scaled per serial).

    .venv/bin/python benchmarks/fleet.py [--serials 10000] [--sessions 10] [--repeat 3]

Target (issue 15): 100,000 rows analysed in at most 1 s. Prints the times and the ratio; also
checks that both give the same flags and slopes (to 1e-9).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from scipy.stats import chi2  # noqa: E402

from benchmarks._baselines import best_of, machine_note  # noqa: E402
from pipeline.archive.schemas import METHODS  # noqa: E402
from pipeline.core.spec import parse_spec  # noqa: E402
from pipeline.fleet.analytics import FLAG_P, analyse  # noqa: E402
from pipeline.fleet.synthetic import synthetic_fleet  # noqa: E402

SPEC = {"spec": {"name": "bench", "method": "auto"},
        "limits": {"gyro_bias_abs_dph": 1.0, "gyro_bias_sigma_dph": 0.05,
                   "gyro_arw_dpsh": 0.012}}


def baseline(rows: list[dict]) -> dict[tuple[str, str, str], tuple[bool, float | None]]:
    """Per serial, method, axis: (flagged, drift slope) by a Python loop over the rows."""
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        if r["status"] == "ok":
            groups[r["serial"]].append(r)
    t0 = min(r["start_utc"] for r in rows)
    out = {}
    for serial, sessions in groups.items():
        for m in METHODS:
            for a in "xyz":
                b = [s[f"{m}_{a}_dph"] for s in sessions]
                sig = [s[f"{m}_sigma_{a}_dph"] for s in sessions]
                x = [(s["start_utc"] - t0).total_seconds() / 86400 for s in sessions]
                n = len(b)
                statistics.stdev(b)
                w = [1 / v**2 for v in sig]
                sw = sum(w)
                bw = sum(wi * bi for wi, bi in zip(w, b, strict=True)) / sw
                c2 = sum(((bi - bw) / si) ** 2 for bi, si in zip(b, sig, strict=True))
                flagged = chi2.sf(c2, n - 1) < FLAG_P
                xw = sum(wi * xi for wi, xi in zip(w, x, strict=True)) / sw
                sxx = sum(wi * (xi - xw) ** 2 for wi, xi in zip(w, x, strict=True))
                sxy = sum(wi * (xi - xw) * (bi - bw) for wi, xi, bi in zip(w, x, b, strict=True))
                slope = sxy / sxx if max(x) - min(x) >= 1 and n >= 3 else None
                out[(serial, m, a)] = (bool(flagged), slope)
    # robust z of each serial's weighted mean, per quantity
    for m in METHODS:
        for a in "xyz":
            vals = []
            for sessions in groups.values():
                w = [1 / s[f"{m}_sigma_{a}_dph"] ** 2 for s in sessions]
                vals.append(sum(wi * s[f"{m}_{a}_dph"] for wi, s in zip(w, sessions,
                                                                         strict=True)) / sum(w))
            med = statistics.median(vals)
            mad = statistics.median(abs(v - med) for v in vals)
            [0.6745 * (v - med) / mad for v in vals]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--serials", type=int, default=10_000)
    ap.add_argument("--sessions", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline-serials", type=int, default=1000,
                    help="serials the baseline loop runs on; its time is scaled per serial")
    args = ap.parse_args()
    turn_on = np.where(np.arange(args.serials) % 50 == 0, 0.1, 0.0)
    table = synthetic_fleet(args.serials, args.sessions, seed=3, turn_on_dph=turn_on,
                            drift_dph_per_day=0.001)
    spec = parse_spec(SPEC)
    print(machine_note())
    print(f"fleet table: {table.height} rows ({args.serials} serials x {args.sessions} "
          f"sessions), {table.width} columns")
    analyse(table, spec)  # warm-up (polars thread pool, scipy import)
    t_ours, times, result = best_of(args.repeat, lambda: analyse(table, spec))
    n_base = min(args.baseline_serials, args.serials)
    rows = table.head(n_base * args.sessions).to_dicts()
    t_slice, _, ref = best_of(1, lambda: baseline(rows))
    t_base = t_slice * args.serials / n_base
    rep = result.repeatability
    mismatch = 0
    checked = 0
    for r in rep.iter_rows(named=True):
        key = (r["serial"], r["method"], r["axis"])
        if key not in ref:
            continue
        checked += 1
        flagged, slope = ref[key]
        ours = r["drift_dph_per_day"]
        if flagged != r["flagged"] or (slope is None) != (ours is None) or (
                slope is not None and not math.isclose(slope, ours, rel_tol=1e-9, abs_tol=1e-12)):
            mismatch += 1
    print(f"analyse (polars):      {t_ours:.3f} s (best of {args.repeat}: "
          f"{', '.join(f'{t:.3f}' for t in times)})")
    print(f"baseline (Python loop): {t_base:.3f} s (scaled from {t_slice:.3f} s on {n_base} "
          "serials)")
    print(f"ratio: {t_base / t_ours:.1f}x; flags and slopes that differ: {mismatch} of "
          f"{checked} compared")
    print(f"target <= 1 s for 100,000 rows: {'PASS' if t_ours <= 1.0 else 'FAIL'}"
          f"{'' if table.height == 100_000 else ' (not the target size)'}")


if __name__ == "__main__":
    main()
