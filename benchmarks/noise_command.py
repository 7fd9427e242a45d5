"""`pipeline noise`'s analysis of an archive against one plain read of its /imu/data.

    .venv/bin/python benchmarks/noise_command.py [--hours 1] [--rate 100] [--repeat 3]

Setup, once, in a temporary directory: a simulated still record of ``--hours`` at ``--rate``
ingested into a raw archive. Baseline: one pass of ``ArchiveReader.iter_imu`` over
``/imu/data`` (what any reader of the archive pays). Measured in the same process: the noise
stage's two passes (1-s block sums and the still seconds, then the IEEE 952 analysis of
them, :func:`pipeline.noise.stage.analyse_input`) and Kalibr's values. Printed: best wall
times and their ratio to the baseline, and the samples a second. Informational: exit code 0.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._baselines import best_of, machine_note  # noqa: E402
from pipeline.archive.reader import ArchiveReader  # noqa: E402
from pipeline.ingest.stage import ingest  # noqa: E402
from pipeline.noise.kalibr import kalibr_file  # noqa: E402
from pipeline.noise.stage import analyse_input, archive_input  # noqa: E402
from pipeline.sim.config import SimConfig  # noqa: E402
from pipeline.sim.stage import simulate_to_file  # noqa: E402


def _read_once(path: Path) -> int:
    return sum(len(b["log_time_ns"]) for b in ArchiveReader(path).iter_imu(min_samples=1 << 16))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=1.0, help="record length [h]")
    parser.add_argument("--rate", type=float, default=100.0, help="output rate [Hz]")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs of each; the best "
                        "counts")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        dump, archive = Path(tmp) / "u.bin", Path(tmp) / "u.mcap"
        simulate_to_file(SimConfig(duration_s=args.hours * 3600.0, rate_hz=args.rate), dump)
        ingest(dump, archive)
        analyse_input(archive_input(archive))  # warm-up: numba's cache, the imports
        read_s, _, n = best_of(args.repeat, lambda: _read_once(archive))
        noise_s, _, result = best_of(args.repeat, lambda: analyse_input(archive_input(archive)))
        kalibr_file(result.analysis, rate_hz=result.rate_hz, topic=result.topic)
    print(machine_note())
    print(f"{n} samples ({args.hours:g} h at {args.rate:g} Hz)")
    print(f"read /imu/data once (baseline)   {read_s:8.3f} s")
    print(f"noise stage, two passes          {noise_s:8.3f} s   ({noise_s / read_s:.2f}x the "
          f"baseline, {n / noise_s / 1e6:.2f} M samples/s)")


if __name__ == "__main__":
    main()
