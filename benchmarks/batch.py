"""`pipeline batch` of 8 paper-length dumps (4250 s at 100 Hz each) through ``--engine local``
and ``--engine dask`` (its own LocalCluster) on this machine: wall time, units per minute, and
the parallel efficiency of each beside the baseline run in the same process, one unit through a
one-worker batch (``--jobs 1``).

    .venv/bin/python benchmarks/batch.py [--units 8] [--jobs N]

parallel efficiency = (units x one-unit time) / (workers x wall time); the dask engine's
overhead = dask wall / local wall - 1 (issue 15: at most 15 %). Each batch is the real CLI in
a subprocess, as a user runs it, fleet table written; the rows of both engines are compared.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import polars as pl

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._baselines import ROOT, SESSION_TOML, machine_note, pipeline_cli  # noqa: E402


def timed_batch(inputs: str, out: Path, *args: str) -> float:
    """Wall time [s] of ``pipeline batch INPUTS -o OUT ARGS`` in a subprocess."""
    cmd = [sys.executable, "-m", "pipeline", "batch", inputs, "-o", str(out), "--session",
           str(SESSION_TOML), "--quiet", *args]
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--units", type=int, default=8)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    print(machine_note())
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        dumps = work / "dumps"
        dumps.mkdir()
        for i in range(args.units):
            pipeline_cli("simulate", dumps / f"unit{i}.bin", "--preset", "paper", "--seed",
                         str(100 + i), "--serial", f"SN-{i:03d}")
        print(f"{args.units} paper-length dumps (4250 s at 100 Hz), {args.jobs} workers")
        one = timed_batch(str(dumps / "unit0.bin"), work / "one", "--jobs", "1")
        print(f"baseline: one unit, one worker: {one:.1f} s (interpreter, imports, numba cache "
              "and the unit)")
        walls = {}
        for engine in ("local", "dask"):
            walls[engine] = timed_batch(str(dumps), work / engine, "--engine", engine,
                                        "--jobs", str(args.jobs))
        for engine, wall in walls.items():
            eff = args.units * one / (args.jobs * wall)
            print(f"--engine {engine:<5}: {wall:6.1f} s, {60 * args.units / wall:5.1f} units/min, "
                  f"parallel efficiency {eff:.0%}")
        overhead = walls["dask"] / walls["local"] - 1
        print(f"dask overhead over local: {overhead:+.1%} (target <= +15 %: "
              f"{'PASS' if overhead <= 0.15 else 'FAIL'})")
        drop = ["processed", "rrd", "passport"]
        same = pl.read_parquet(work / "local" / "fleet.parquet").drop(drop).equals(
            pl.read_parquet(work / "dask" / "fleet.parquet").drop(drop))
        print(f"rows identical between the engines: {same}")


if __name__ == "__main__":
    main()
