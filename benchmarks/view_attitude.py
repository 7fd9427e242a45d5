"""Benchmark of the multi-position view's 3D attitude (``pipeline/view/attitude_track.py``).

Usage: ``.venv/bin/python benchmarks/view_attitude.py [--hours 1] [--rate-hz 400]``.

``/imu/data``-like blocks of 65,536 samples (a record turning about changing axes, the
columns ``iter_imu`` gives) are fed to the attitude integrator and, as the baseline in the
same process, to the view's envelope reduction that every recording makes of the same blocks
(:class:`pipeline.view.envelope.ImuReducer`, at 10 Hz). Printed: the best of three of each,
the ratio, the time a sample, and the peak of traced memory beyond the blocks themselves (the
attitude keeps its 20 Hz rows; the blocks are made before the timing).
"""

from __future__ import annotations

import argparse
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.archive.metadata.error_model import ErrorModelRecord, coefficient_keys  # noqa: E402
from pipeline.core.units import NS_PER_S  # noqa: E402
from pipeline.view.attitude_track import AttitudeIntegrator  # noqa: E402
from pipeline.view.load import ImuPlan  # noqa: E402
from pipeline.view.timeseries import raw_block  # noqa: E402

BLOCK = 1 << 16
ROUNDS = 3


def blocks(n: int, period_s: float) -> list[dict[str, np.ndarray]]:
    """``n`` samples of a unit turning at up to 20 deg/s about slowly changing axes, gravity
    along its z, as ``iter_imu`` blocks (log time [ns], rates [rad/s], forces [m/s^2])."""
    rng = np.random.default_rng(1)
    out = []
    for a in range(0, n, BLOCK):
        k = np.arange(a, min(a + BLOCK, n))
        t = k * period_s
        rate = np.radians(20.0) * np.stack([np.sin(0.01 * t), np.cos(0.013 * t),
                                            np.sin(0.007 * t)], axis=1)
        rate += 1e-5 * rng.standard_normal(rate.shape)
        force = np.tile([0.0, 0.0, 9.81], (len(k), 1)) + 1e-3 * rng.standard_normal(rate.shape)
        out.append({"log_time_ns": ((k + 1) * round(period_s * NS_PER_S)).astype(np.int64),
                    "angular_velocity_radps": rate, "linear_acceleration_mps2": force})
    return out


def model() -> ErrorModelRecord:
    """A record of small coefficients, all observable, one static position at the start."""
    n = len(coefficient_keys())
    return ErrorModelRecord(tuple(np.full(n, 10.0)), tuple(np.ones(n)), (True,) * n, "gauge",
                            ((0.0, 10.0), (20.0, 30.0)), ((10.0, 20.0),), (90.0,), ("X",),
                            1.0, 3)


def timed(fn) -> tuple[float, int]:
    """Best of :data:`ROUNDS` wall seconds, and the traced peak [bytes] of one more run."""
    best = float("inf")
    for _ in range(ROUNDS):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return best, peak


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--rate-hz", type=float, default=400.0)
    args = ap.parse_args()
    period_s = 1.0 / args.rate_hz
    n = int(args.hours * 3600 * args.rate_hz)
    data = blocks(n, period_s)
    plan = ImuPlan(0, period_s, raw_block(period_s, 10.0, n), n)

    def envelope() -> None:
        reducer = plan.reducer()
        for cols in data:
            reducer.add(cols)
        reducer.result()

    def attitude() -> None:
        integ = AttitudeIntegrator(model(), 55.75, 0.0)
        integ.start(plan)
        for cols in data:
            integ.add(cols)
        integ.result()

    env_s, env_peak = timed(envelope)
    att_s, att_peak = timed(attitude)
    print(f"{n:,} samples ({args.hours:g} h at {args.rate_hz:g} Hz), blocks of {BLOCK:,}")
    print(f"  envelope (baseline, 10 Hz)  {env_s:7.3f} s  {env_s / n * 1e6:6.3f} us/sample  "
          f"peak {env_peak / 2**20:6.1f} MiB")
    print(f"  attitude (20 Hz rows)       {att_s:7.3f} s  {att_s / n * 1e6:6.3f} us/sample  "
          f"peak {att_peak / 2**20:6.1f} MiB")
    print(f"  ratio attitude / envelope   {att_s / env_s:7.2f}x")


if __name__ == "__main__":
    main()
