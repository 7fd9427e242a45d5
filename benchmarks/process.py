"""`pipeline process` of the paper's 4250 s archive (425,000 samples) beside its parts' baselines.

    .venv/bin/python benchmarks/process.py [--repeat 3] [--read-n 20000] [--nav-n 2000]
                                           [--write-n 20000] [--archive RAW.mcap]

Setup, once, in a temporary directory: ``pipeline simulate --preset paper`` and ``pipeline
ingest --session sample_logs/test-stand.session.toml`` (or --archive). Then
:func:`pipeline.process.process` with the defaults: one warm-up run (fills the numba cache),
then best of --repeat. Every run is broken down by wrapping the stage's own calls with timers
(the real functions run; exclusive times, so a navigate() inside traditional_estimate counts as
navigator, not estimators): read, span/motion, calibrate (navigator / estimators / noise /
verification / rest), write.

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
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._baselines import (  # noqa: E402
    machine_note,
    make_paper_archive,
    nav_reference_s_per_sample_run,
    read_baseline_s,
    write_baseline_s,
)

TARGET_S = 3.0
PARTS = ("read", "span/motion", "navigator", "estimators", "noise", "verification",
         "calibrate rest", "write", "rest")


class Stopwatch:
    """Exclusive wall time per category of wrapped calls (nested calls subtract from their
    caller), and the (B, N) of every navigate() call."""

    def __init__(self) -> None:
        self.times: dict[str, float] = defaultdict(float)
        self.nav_calls: list[tuple[int, int]] = []
        self._stack: list[list[float]] = []

    def wrap(self, fn: Callable[..., Any], category: str) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            if category == "navigator":
                # navigate(dtheta, dv, *, ..., gains=(B, 3) rows, ...)
                self.nav_calls.append((np.atleast_2d(kwargs["gains"]).shape[0], len(args[0])))
            self._stack.append([time.perf_counter(), 0.0])
            try:
                return fn(*args, **kwargs)
            finally:
                start, children = self._stack.pop()
                elapsed = time.perf_counter() - start
                self.times[category] += elapsed - children
                if self._stack:
                    self._stack[-1][1] += elapsed

        return timed


@contextmanager
def instrumented(watch: Stopwatch) -> Iterator[None]:
    """Wrap the process stage's calls with ``watch`` timers; restore them afterwards."""
    import pipeline.nav.calibration as cal
    import pipeline.nav.estimators as est
    import pipeline.nav.verify as ver
    import pipeline.process as proc
    import pipeline.spans as spans
    from pipeline.archive.writer import ArchiveWriter

    targets = [
        (proc, "read_imu_record", "read"),
        (proc, "choose_span", "span/motion"),
        (proc, "assess_motion", "span/motion"),
        (spans, "detect_motion", "span/motion"),
        (proc, "quietest_start", "span/motion"),
        (proc, "calibrate", "calibrate rest"),
        (cal, "navigate", "navigator"),
        (est, "navigate", "navigator"),
        (ver, "navigate", "navigator"),
        (cal, "noise_levels", "noise"),
        (cal, "direct_estimate", "estimators"),
        (cal, "controlled_estimate", "estimators"),
        (cal, "traditional_estimate", "estimators"),
        (cal, "predict_controlled", "estimators"),
        (cal, "choose_gains", "estimators"),
        (cal, "verify", "verification"),
        (proc, "_copy_inputs", "write"),
        (proc, "_write_nav", "write"),
        (proc, "_write_estimates", "write"),
        (ArchiveWriter, "__enter__", "write"),
        (ArchiveWriter, "__exit__", "write"),
    ]
    saved = [(obj, name, getattr(obj, name)) for obj, name, _ in targets]
    try:
        for obj, name, category in targets:
            setattr(obj, name, watch.wrap(getattr(obj, name), category))
        yield
    finally:
        for obj, name, fn in saved:
            setattr(obj, name, fn)


def timed_process(archive: Path, output: Path) -> tuple[float, Stopwatch]:
    """One instrumented process() run: (wall time [s], its breakdown)."""
    from pipeline.process import ProcessOptions, process

    watch = Stopwatch()
    with instrumented(watch):
        t0 = time.perf_counter()
        process(archive, output, ProcessOptions(overwrite=True))
        total = time.perf_counter() - t0
    watch.times["rest"] = total - sum(watch.times.values())
    return total, watch


def process_baseline(archive: Path, processed: Path, watch: Stopwatch, workdir: Path,
                     read_n: int, nav_n: int, write_n: int) -> dict[str, Any]:
    """Scaled baseline times of read, navigator and write for one process() run's work."""
    from pipeline.archive.reader import read_imu_record

    rec, _ = read_imu_record(archive)
    read_s, read_all, read_sl = read_baseline_s(archive, read_n)
    per_run = nav_reference_s_per_sample_run(rec.dtheta_rad, rec.dv_mps, rec.period_s, nav_n)
    sample_runs = sum(b * n for b, n in watch.nav_calls)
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
    calls = ", ".join(f"B={b} x {n}" for b, n in watch.nav_calls)
    base_total = 0.0
    print(f"  {'part':<16} {'ours [s]':>9} {'baseline [s]':>13}  baseline")
    for part in PARTS:
        ours = watch.times.get(part, 0.0)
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
