"""`pipeline ingest` of a ROS bag at 400 Hz: wall time and peak memory against the bag's length.

    .venv/bin/python benchmarks/rosbag.py [--hours 0.25 1] [--rate-hz 400]
                                          [--form ros2-mcap|ros2-sqlite3|ros1]

Each bag is written once (one ``sensor_msgs/msg/Imu`` serialized by rosbags, its header stamp
patched per message, 1 % of the stamps swapped out of order), then ingested in a fresh
interpreter which prints its own peak resident set at its end (:data:`OWN_PEAK`: ``VmHWM``, the
high-water mark of the address space it has had since it started). Not ``ru_maxrss``: on Linux
a child's ``ru_maxrss`` (its own, or the parent's ``RUSAGE_CHILDREN``) starts at the peak of
the process that spawned it (the peak of the parent's address space is carried over when the
child execs), and this process has just written the bag, 1.4 GB at 8 h. Bounded memory means
the peak stays flat while the bag grows: only the stamps, the permutation and the sample
numbers (about 25 bytes a sample) grow with it. Not a test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

NS_PER_S = 1_000_000_000
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # tests.support: the bag writer the tests use

INGEST = """
import sys
from pathlib import Path
from pipeline.core.session import Session
from pipeline.ingest.stage import ingest
ingest(Path(sys.argv[1]), Path(sys.argv[2]), session=Session(latitude_deg=55.75),
       overwrite=True)
"""
#: Appended to :data:`INGEST`: print the interpreter's own peak resident set [KiB] (Linux).
OWN_PEAK = """
with open("/proc/self/status") as status:
    print(next(line.split()[1] for line in status if line.startswith("VmHWM:")))
"""


def write_bag(path: Path, form: str, n: int, rate_hz: float) -> Path:
    """A bag of ``n`` Imu messages at ``rate_hz`` (one message, its stamp patched; 1 % of the
    stamps swapped out of order), logged every 2.5 ms."""
    from tests.support.ros_bags import write_same_messages

    stamps = 1_700_000_000 * NS_PER_S + np.rint(
        np.arange(1, n + 1) * (NS_PER_S / rate_hz)).astype(np.int64)
    stamps[1::100], stamps[0::100] = stamps[0::100], stamps[1::100].copy()
    log_ns = int(stamps[0]) + np.arange(n, dtype=np.int64) * 2_500_000
    return write_same_messages(path, form, stamps, topic="/imu/data", w=(1e-5, 2e-5, 3e-5),
                               f=(0.0, 0.0, 9.8), log_ns=log_ns)


def ingest_peak(bag: Path, out: Path) -> tuple[float, float]:
    """(wall s, peak resident set MiB) of ingesting ``bag`` in a fresh interpreter: its own
    peak (:data:`OWN_PEAK`), whatever this process's was."""
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", INGEST + OWN_PEAK, str(bag), str(out)],
                          check=True, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    return wall, int(done.stdout.split()[-1]) / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, nargs="+", default=[0.25, 1.0])
    ap.add_argument("--rate-hz", type=float, default=400.0)
    ap.add_argument("--form", default="ros2-mcap", choices=("ros2-mcap", "ros2-sqlite3", "ros1"))
    args = ap.parse_args()
    print(f"{'hours':>6} {'samples':>10} {'write s':>8} {'ingest s':>9} {'us/sample':>10} "
          f"{'peak MiB':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for hours in sorted(args.hours):
            n = int(hours * 3600 * args.rate_hz)
            name = "unit.bag" if args.form == "ros1" else "unit"
            t0 = time.perf_counter()
            bag = write_bag(Path(tmp) / f"{hours:g}h-{name}", args.form, n, args.rate_hz)
            if args.form == "ros2-mcap":
                bag = next(bag.glob("*.mcap"))
            written = time.perf_counter() - t0
            wall, peak = ingest_peak(bag, Path(tmp) / "out.mcap")
            print(f"{hours:>6g} {n:>10} {written:>8.1f} {wall:>9.1f} {wall / n * 1e6:>10.2f} "
                  f"{peak:>8.0f}", flush=True)


if __name__ == "__main__":
    main()
