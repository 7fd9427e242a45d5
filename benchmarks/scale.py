"""`pipeline run` on long and high-rate records: wall time, peak memory, the per-sample slope.

    .venv/bin/python benchmarks/scale.py [--quick] [--keep-going] [--dir DIR]

Issue 14's records, generated on the fly with the simulator into a temporary directory (never
committed, removed at the end): the paper's 4250 s at 100 Hz (0.43 M samples), 8 h at 400 Hz
(11.5 M) and 24 h at 100 Hz (8.6 M); ``--quick`` runs 600 s at 100 Hz, 1 h at 200 Hz and 1 h at
400 Hz instead. Each record is one ``python -m pipeline run DUMP -o DIR --session
sample_logs/test-stand.session.toml --quiet`` subprocess as a user runs it (interpreter start,
imports, numba cache load, ingest, process, view), timed by wall clock, with its peak resident
set from ``/usr/bin/time -v`` (else ``getrusage(RUSAGE_CHILDREN)``), which count KiB; printed in
MB (10^6 bytes, the targets' unit) and in MiB. One warm-up run on a short
record fills the numba cache first. Prints per record: samples, wall, peak, us per sample,
the size of the ``.rrd`` and of everything the run wrote; then the least-squares slopes of
wall time and peak memory against samples (us and bytes per sample) and the targets (<= 1 GB
peak at any length, 8 h at 400 Hz in <= 60 s, the paper's record in <= 4.5 s idle and <= 400 MB,
its .rrd <= 100 MB) as PASS/FAIL. The paper's first 3 s target was retired (issue 33: it was set
before ``run`` made the certificate; a run cannot import Rerun, matplotlib and numba in much less
than 1.5 s). Then a ROS 2 bag of ``--bag-hours`` at 400 Hz (8 h; 1 h with ``--quick``; 0: none)
is written by rosbags and ingested in a fresh interpreter (``benchmarks/rosbag.py``'s writer and
measure): its peak against the same 1 GB.
A fixed workload that holds none of the project's code, the first touch of 256 MB of fresh
memory and a 128 MB fsynced write to the records' directory are timed before and after the
records (the host, memory and disk yardsticks), so runs of different days can be compared by
the host's speed, its fresh memory and its disk at the time.
The fixed cost of a run, which no streaming can lower, is printed beside the paper's check:
the wall of a 600 s record at 100 Hz (the floor: every stage's fixed work, the certificate's
figures and the view's set-up among them, on 60 k samples) and of an interpreter that only
imports what ``pipeline run`` imports (:data:`RUN_IMPORTS`); both are medians of
:data:`FLOOR_REPEAT` runs, before the records. The paper's target holds only if the floor
plus the paper's own samples fit in it.
Informational: the exit code is 0 whatever the numbers.

The run writes about 280 bytes a sample (two archives, the ``.rrd``, the certificate): 3.2 GB
at 8 h and 400 Hz, so on a disk that sustains 60 MB/s (this machine's virtual disk once its
burst is spent; 1.1 GB/s before) the writes alone take most of a minute. ``--dir /dev/shm``
puts the records and outputs in memory (about 5 GB) to measure the pipeline without the disk.

Dumps are written piece by piece (:func:`write_long_dump`), so generating a day of samples
needs the memory of one piece, not of the record: each piece is the simulator's record of
``PIECE_S`` seconds continuing the previous one (unit time, sequence counter and the warm-up
temperature curve carry on; the noise seed is the piece's index), converted to 52-byte frames
with their CRCs and appended to the file.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._baselines import (  # noqa: E402
    MB_PER_MIB,
    ROOT,
    disk_yardstick_mbps,
    host_yardstick_s,
    machine_note,
    memory_yardstick_gbps,
    run_pipeline,
)
from pipeline.sim.config import SimConfig  # noqa: E402
from pipeline.sim.encode import fill_crc, record_to_frames  # noqa: E402
from pipeline.sim.record import simulate_record  # noqa: E402

PIECE_S = 600.0
FULL = [("paper 4250 s @ 100 Hz", 4250.0, 100.0), ("8 h @ 400 Hz", 8 * 3600.0, 400.0),
        ("24 h @ 100 Hz", 24 * 3600.0, 100.0)]
QUICK = [("600 s @ 100 Hz", 600.0, 100.0), ("1 h @ 200 Hz", 3600.0, 200.0),
         ("1 h @ 400 Hz", 3600.0, 400.0)]
TARGET_PEAK_MB = 1000.0
#: The floor's record (module docstring) and how often it and the imports alone are timed.
FLOOR = ("floor 600 s @ 100 Hz", 600.0, 100.0)
FLOOR_REPEAT = 3
#: What ``pipeline run`` imports (the certificate brings matplotlib; the view, Rerun).
RUN_IMPORTS = "import pipeline.cli.app, pipeline.run, pipeline.certificate.stage, " \
    "pipeline.certificate.build, pipeline.view.stage"


def write_long_dump(path: Path, duration_s: float, rate_hz: float, seed: int = 1) -> int:
    """Write a fault-free binary dump of ``duration_s`` at ``rate_hz`` piece by piece (module
    docstring); return the number of frames."""
    base = SimConfig(duration_s=duration_s, rate_hz=rate_hz, seed=seed)
    n_total = base.n_samples
    per_piece = int(round(PIECE_S * rate_hz))
    written = 0
    with open(path, "wb") as fh:
        while written < n_total:
            n = min(per_piece, n_total - written)
            t0 = written / rate_hz  # record time at the start of the piece
            temp0 = base.temp_end_c + (base.temp_start_c - base.temp_end_c) * math.exp(
                -t0 / base.temp_tau_s)
            cfg = dataclasses.replace(
                base, duration_s=n / rate_hz, time_start_s=base.time_start_s + t0,
                sequence_start=written, seed=seed * 1_000_003 + written // per_piece,
                temp_start_c=temp0)
            record, _ = simulate_record(cfg)
            frames = record_to_frames(record)
            fill_crc(frames)
            fh.write(frames.tobytes())
            written += n
    return written


def imports_alone_s() -> float:
    """Wall [s] of ``python -c RUN_IMPORTS`` (interpreter start and the run's imports)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", RUN_IMPORTS], check=True, cwd=ROOT)
    return time.perf_counter() - t0


def floor_s(work: Path) -> tuple[int, float, float]:
    """(samples, median wall [s], median ``imports_alone_s``) of the floor's record."""
    _label, duration_s, rate_hz = FLOOR
    dump = work / "floor.bin"
    n = write_long_dump(dump, duration_s, rate_hz)
    walls, imports = [], []
    for _ in range(FLOOR_REPEAT):
        walls.append(run_pipeline(dump, work / "floor")[0])
        imports.append(imports_alone_s())
    shutil.rmtree(work / "floor")
    dump.unlink()
    return n, statistics.median(walls), statistics.median(imports)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter records (minutes)")
    parser.add_argument("--keep-going", action="store_true",
                        help="go on to the next record when a run fails")
    parser.add_argument("--dir", type=Path, default=None,
                        help="where the records and outputs go (default: the system's temp)")
    parser.add_argument("--bag-hours", type=float, default=None,
                        help="length of the ROS 2 bag at 400 Hz ingested last (default 8, "
                             "1 with --quick; 0: none)")
    args = parser.parse_args()
    cases = QUICK if args.quick else FULL
    print(machine_note())
    yard_before_s = host_yardstick_s()
    mem_before = memory_yardstick_gbps()
    rows = []
    with tempfile.TemporaryDirectory(prefix="scale-", dir=args.dir) as tmp:
        work = Path(tmp)
        disk_before = disk_yardstick_mbps(work)
        warm = work / "warm.bin"
        write_long_dump(warm, 120.0, 100.0)
        run_pipeline(warm, work / "warm")
        floor_n, floor_wall, imports_wall = floor_s(work)
        print(f"{FLOOR[0]:24s} {floor_n / 1e6:6.2f} M samples  wall {floor_wall:7.2f} s "
              f"(median of {FLOOR_REPEAT}); interpreter and the run's imports alone "
              f"{imports_wall:.2f} s", flush=True)
        for label, duration_s, rate_hz in cases:
            dump = work / "rec.bin"
            t0 = time.perf_counter()
            n = write_long_dump(dump, duration_s, rate_hz)
            gen_s = time.perf_counter() - t0
            out = work / "out"
            try:
                wall, peak_mib = run_pipeline(dump, out)
            except RuntimeError as exc:
                print(f"{label}: {exc}")
                if not args.keep_going:
                    raise SystemExit(1) from None
                continue
            rrd_mb = sum(p.stat().st_size for p in out.glob("*.rrd")) / 1e6
            written_gb = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1e9
            peak_mb = peak_mib * MB_PER_MIB
            rows.append((label, n, wall, peak_mb, rrd_mb))
            print(f"{label:24s} {n / 1e6:6.2f} M samples  wall {wall:7.2f} s  peak "
                  f"{peak_mb:5.0f} MB ({peak_mib:.0f} MiB)  {wall / n * 1e6:5.2f} us/sample  "
                  f".rrd {rrd_mb:6.1f} MB  "
                  f"wrote {written_gb:.2f} GB  (dump generated in {gen_s:.0f} s)", flush=True)
            shutil.rmtree(out)
            dump.unlink()
        disk_after = disk_yardstick_mbps(work)
    print(f"host yardstick (benchmarks._baselines.host_yardstick_s): {yard_before_s:.3f} s "
          f"before the records, {host_yardstick_s():.3f} s after; memory "
          f"(memory_yardstick_gbps): {mem_before:.2f} GB/s before, "
          f"{memory_yardstick_gbps():.2f} GB/s after; the records' disk "
          f"(disk_yardstick_mbps): {disk_before:.0f} MB/s before, {disk_after:.0f} MB/s after")
    if len(rows) >= 2:
        n = np.array([r[1] for r in rows], float)
        for name, col, unit, scale in (("wall", 2, "us", 1e6), ("peak", 3, "bytes", 1e6)):
            y = np.array([r[col] for r in rows], float)
            slope, icpt = np.polyfit(n, y, 1)
            print(f"slope of {name} vs samples: {slope * scale:.3g} {unit}/sample "
                  f"(intercept {icpt:.3g} {'s' if col == 2 else 'MB'})")
    print()
    for label, n_samples, wall, peak, rrd_mb in rows:  # peak [MB]
        checks = [f"peak <= {TARGET_PEAK_MB:g} MB: {'PASS' if peak <= TARGET_PEAK_MB else 'FAIL'}"]
        if label.startswith("8 h @ 400"):
            checks.append(f"wall <= 60 s: {'PASS' if wall <= 60 else 'FAIL'}")
            checks.append(f".rrd <= 100 MB: {'PASS' if rrd_mb <= 100 else 'FAIL'}")
        if label.startswith("paper"):
            above_us = (wall - floor_wall) / max(n_samples - floor_n, 1) * 1e6
            checks.append(f"wall <= 4.5 s idle: {'PASS' if wall <= 4.5 else 'FAIL'} (the floor "
                          f"{floor_wall:.2f} s, of it imports {imports_wall:.2f} s; the "
                          f"samples above it {above_us:.2f} us each)")
            checks.append(f"peak <= 400 MB: {'PASS' if peak <= 400 else 'FAIL'} "
                          f"({peak:.0f} MB = {peak / MB_PER_MIB:.0f} MiB)")
        print(f"{label}: " + "; ".join(checks))
    bag_hours = args.bag_hours if args.bag_hours is not None else (1.0 if args.quick else 8.0)
    if bag_hours > 0:
        bag_peak(bag_hours, args.dir)


def bag_peak(hours: float, where: Path | None, rate_hz: float = 400.0) -> None:
    """Write a ROS 2 MCAP bag of ``hours`` at ``rate_hz`` and print its ingest's wall and peak
    against :data:`TARGET_PEAK_MB` (issue 30: bounded memory for any source)."""
    from benchmarks.rosbag import ingest_peak, write_bag

    n = int(hours * 3600 * rate_hz)
    with tempfile.TemporaryDirectory(prefix="scale-bag-", dir=where) as tmp:
        t0 = time.perf_counter()
        bag = next(write_bag(Path(tmp) / "unit", "ros2-mcap", n, rate_hz).glob("*.mcap"))
        written = time.perf_counter() - t0
        # the ingest's own peak, not ru_maxrss: that of a child starts at this process's peak
        wall, peak_mib = ingest_peak(bag, Path(tmp) / "o.mcap")
    peak = peak_mib * MB_PER_MIB
    verdict = "PASS" if peak <= TARGET_PEAK_MB else "FAIL"
    print(f"ROS 2 bag {hours:g} h @ {rate_hz:g} Hz: {n / 1e6:.2f} M messages (written in "
          f"{written:.0f} s), ingest wall {wall:.0f} s, peak {peak:.0f} MB "
          f"({peak_mib:.0f} MiB): "
          f"peak <= {TARGET_PEAK_MB:g} MB: {verdict}")


if __name__ == "__main__":
    main()
