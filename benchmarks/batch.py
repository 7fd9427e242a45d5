"""`pipeline batch` of 8 paper-length dumps (4250 s at 100 Hz each) through ``--engine local``
and ``--engine dask`` (its own LocalCluster) on this machine: wall time, units per minute, and
the parallel efficiency of each beside the baseline run in the same process, the same units
one after the other through a one-worker batch (``--engine local --jobs 1``).

    .venv/bin/python benchmarks/batch.py [--units 8] [--jobs N] [--repeat 1]

parallel efficiency = serial wall / (workers x wall), start-up included (the one-worker batch
pays one start, a batch of N workers pays N at once); the dask engine's overhead = dask wall /
local wall - 1 (issue 15: at most 15 %). The engines run in the order local, dask, dask, local
... (``--repeat`` pairs), so that a load that changes during the run weighs on both alike;
the figures are the means of each engine's runs. Also printed: one unit through a one-worker
batch (the fixed cost of a batch: serial wall minus (units - 1) x this one's share), and the
start and close of the dask engine's local cluster alone. Each batch is the real CLI in a
subprocess, as a user runs it, fleet table written; the rows of every run are compared.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import polars as pl

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._baselines import ROOT, SESSION_TOML, machine_note, pipeline_cli  # noqa: E402

PATH_COLUMNS = ["processed", "rrd", "passport"]


def timed_batch(inputs: str, out: Path, *args: str) -> float:
    """Wall time [s] of ``pipeline batch INPUTS -o OUT ARGS`` in a subprocess."""
    cmd = [sys.executable, "-m", "pipeline", "batch", inputs, "-o", str(out), "--session",
           str(SESSION_TOML), "--quiet", *args]
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True)
    return time.perf_counter() - t0


def cluster_start_close_s(workers: int) -> tuple[float, float]:
    """(start, close) wall times [s] of the dask engine's own local cluster, no task run."""
    import dask

    from pipeline.batch.engines import DASK_CONFIG, local_cluster

    with dask.config.set(DASK_CONFIG):
        t0 = time.perf_counter()
        cluster, client = local_cluster(workers)
        t1 = time.perf_counter()
        client.close()
        cluster.close()
    return t1 - t0, time.perf_counter() - t1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--units", type=int, default=8)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--repeat", type=int, default=1, help="pairs of runs of each engine")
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
        serial = timed_batch(str(dumps), work / "serial", "--jobs", "1")
        share = (serial - one) / (args.units - 1) if args.units > 1 else one
        print(f"baseline: the {args.units} units one after the other (--jobs 1): {serial:.1f} s, "
              f"{60 * args.units / serial:.1f} units/min; one unit alone {one:.1f} s: a unit "
              f"{share:.1f} s, the batch's fixed cost {one - share:.1f} s (interpreter, imports, "
              "numba cache)")
        order = ["local", "dask", "dask", "local"] * args.repeat
        walls: dict[str, list[float]] = {"local": [], "dask": []}
        for k, engine in enumerate(order):
            walls[engine].append(timed_batch(str(dumps), work / f"{engine}{k}", "--engine",
                                             engine, "--jobs", str(args.jobs)))
        print(f"(runs in order {', '.join(order)}; load average now "
              f"{os.getloadavg()[0]:.2f})")
        mean = {e: statistics.fmean(w) for e, w in walls.items()}
        for engine, wall in mean.items():
            runs = ", ".join(f"{w:.1f}" for w in walls[engine])
            print(f"--engine {engine:<5}: {wall:6.1f} s (runs {runs}), "
                  f"{60 * args.units / wall:5.1f} units/min, parallel efficiency "
                  f"{serial / (args.jobs * wall):.0%}")
        overhead = mean["dask"] / mean["local"] - 1
        print(f"dask overhead over local: {overhead:+.1%} (target <= +15 %: "
              f"{'PASS' if overhead <= 0.15 else 'FAIL'})")
        reference = pl.read_parquet(work / "serial" / "fleet.parquet").drop(PATH_COLUMNS)
        same = all(pl.read_parquet(work / f"{e}{k}" / "fleet.parquet").drop(PATH_COLUMNS)
                   .equals(reference) for k, e in enumerate(order))
        print(f"rows identical between every run and the serial one: {same}")
        # Last: its nanny sets OMP_NUM_THREADS and the like in this process's environment,
        # which the batches above would have inherited.
        start_s, close_s = cluster_start_close_s(args.jobs)
        print(f"dask engine's local cluster of {args.jobs} workers alone: start {start_s:.1f} s, "
              f"close {close_s:.1f} s")


if __name__ == "__main__":
    main()
