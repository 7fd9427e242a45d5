"""`pipeline process` of the paper's 4250 s archive (425,000 samples) beside its parts' baselines.

    .venv/bin/python benchmarks/process.py [--repeat 3] [--read-n 20000] [--nav-n 2000]
                                           [--write-n 20000] [--archive RAW.mcap]

Setup, once, in a temporary directory: ``pipeline simulate --preset paper`` and ``pipeline
ingest --session sample_logs/test-stand.session.toml`` (or --archive). Then
:func:`pipeline.process.stage.process` with the defaults: one warm-up run (fills the numba cache),
then best of --repeat. Every run is broken down by the stage's own timing marks
(:mod:`pipeline.core.timing`, active under a StageTimer; exclusive times, so a navigate() inside
traditional_estimate counts as navigator, not estimators): read, span/motion, calibrate
(navigator / estimators / noise / verification / rest), write, certificate.

Baseline, the sum of the parts' straightforward forms, each timed on a slice in this process
and scaled per item (printed as such):
- read: mcap ``iter_decoded_messages`` + mcap-ros2-support decode of /imu/data;
- navigator: the per-sample plain-Python kernel (``navigate(reference=True)``) for every
  configuration of every navigate() call the stage makes (sample-runs counted in the run);
- write: mcap ``Writer.add_message`` for every message of the processed archive;
- span/motion, estimators, noise, verification, rest: numpy with no slower form named in
  docs/design.md §6; counted at our own time. Target (docs/design.md §6): <= 3 s.
  No asserts on time.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._baselines import (  # noqa: E402
    machine_note,
    make_paper_archive,
    nav_reference_s_per_sample_run,
    read_baseline_s,
    write_baseline_s,
)
from pipeline.core.timing import NAV_SAMPLE_RUNS, StageTimer  # noqa: E402

TARGET_S = 3.0
PARTS = ("read", "span/motion", "navigator", "estimators", "noise", "verification",
         "calibrate rest", "write", "certificate", "rest")


def timed_process(archive: Path, output: Path) -> tuple[float, StageTimer]:
    """One process() run under a StageTimer: (wall time [s], its breakdown). The stage marks
    its own parts (pipeline.core.timing); "rest" is what no part covers."""
    from pipeline.process.stage import ProcessOptions, process

    with StageTimer() as timer:
        t0 = time.perf_counter()
        process(archive, output, ProcessOptions(overwrite=True))
        total = time.perf_counter() - t0
    timer.times_s["rest"] = total - sum(timer.times_s.values())
    return total, timer


def process_baseline(archive: Path, processed: Path, watch: StageTimer, workdir: Path,
                     read_n: int, nav_n: int, write_n: int) -> dict[str, Any]:
    """Scaled baseline times of read, navigator and write for one process() run's work."""
    from pipeline.archive.reader import read_imu_record

    rec, _ = read_imu_record(archive)
    read_s, read_all, read_sl = read_baseline_s(archive, read_n)
    per_run = nav_reference_s_per_sample_run(rec.dtheta_rad, rec.dv_mps, rec.period_s, nav_n)
    sample_runs = watch.counts[NAV_SAMPLE_RUNS]
    write_s, write_all, write_sl = write_baseline_s(processed, write_n, workdir)
    return {
        "read": read_s, "read_all": read_all, "read_slice": read_sl,
        "navigator": per_run * sample_runs, "nav_per_sample_run_s": per_run,
        "sample_runs": sample_runs, "nav_slice": nav_n,
        "write": write_s, "write_all": write_all, "write_slice": write_sl,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--read-n", type=int, default=20_000, help="read-baseline slice (messages)")
    ap.add_argument("--nav-n", type=int, default=2_000, help="navigator-baseline slice (samples)")
    ap.add_argument("--write-n", type=int, default=20_000, help="write-baseline slice (messages)")
    ap.add_argument("--archive", type=Path, help="raw archive to process (default: simulate)")
    args = ap.parse_args()

    print(f"machine: {machine_note()}")
    with tempfile.TemporaryDirectory(prefix="bench-process-") as tmp:
        workdir = Path(tmp)
        if args.archive is None:
            t0 = time.perf_counter()
            _dump, archive = make_paper_archive(workdir)
            print(f"setup: simulate --preset paper + ingest --session test-stand "
                  f"({time.perf_counter() - t0:.1f} s, once)")
        else:
            archive = args.archive
        out = workdir / "paper.processed.mcap"
        warm_s, _ = timed_process(archive, out)
        runs = [timed_process(archive, out) for _ in range(args.repeat)]
        best_s, watch = min(runs, key=lambda r: r[0])
        base = process_baseline(archive, out, watch, workdir, args.read_n, args.nav_n,
                                args.write_n)
        size_mb = out.stat().st_size / 1e6

    print(f"pipeline process (defaults) of {archive.name}: warm-up {warm_s:.3f} s; best of "
          f"{args.repeat} {best_s:.3f} s (runs {', '.join(f'{r[0]:.3f}' for r in runs)}); "
          f"processed archive {size_mb:.1f} MB")
    calls = f"{watch.calls['navigator']} navigate() calls"
    base_total = 0.0
    print(f"  {'part':<16} {'ours [s]':>9} {'baseline [s]':>13}  baseline")
    for part in PARTS:
        ours = watch.times_s.get(part, 0.0)
        if part in ("read", "navigator", "write"):
            b = base[part]
            how = {
                "read": f"mcap iter_decoded_messages + mcap-ros2 decode, timed on "
                        f"{base['read_slice']} of {base['read_all']} messages, SCALED",
                "navigator": f"plain-Python kernel {1e6 * base['nav_per_sample_run_s']:.1f} "
                             f"us/sample-run (timed on {base['nav_slice']} samples, B=2), "
                             f"SCALED to {base['sample_runs']} sample-runs ({calls})",
                "write": f"mcap Writer.add_message, timed on {base['write_slice']} of "
                         f"{base['write_all']} messages, SCALED",
            }[part]
        else:
            b, how = ours, "(no slower form named; counted at our time)"
        base_total += b
        print(f"  {part:<16} {ours:9.3f} {b:13.3f}  {how}")
    print(f"  {'total':<16} {best_s:9.3f} {base_total:13.3f}  ratio baseline / ours "
          f"{base_total / best_s:.1f}x")
    print(f"target <= {TARGET_S:g} s: {'PASS' if best_s <= TARGET_S else 'FAIL'} "
          f"({best_s:.3f} s)")


if __name__ == "__main__":
    main()
