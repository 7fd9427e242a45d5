"""Noise analysis: timing of the 6-axis Allan analysis and Monte Carlo coverage of the intervals.

Timing (issue 13 target: <= 2 s): an 8 h record at 400 Hz, 11.52 M samples x 6 axes (white
rate noise plus Earth rate and gravity), through ``analyse_noise`` (the Allan accumulator and
the fit of all six axes), beside allantools' ``oadev`` at the same octave taus in the same run
(one axis timed, times 6: allantools has no multi-column form; the scaling is printed).

Coverage: ``--seeds N`` (default 40) simulated records per configuration; for each IEEE 952
term, the share of (record, axis) cases whose 68 % interval holds the simulator's truth,
among the cases where the term is reported resolved (the count is printed). Two records:
SHORT (600 s at 100 Hz: quantization and white noise) and LONG (200,000 s at 1 Hz: bias
instability and rate random walk), the configurations of ``tests/nav/test_noise_truth.py``.
A share of 68 % +- 2 sqrt(0.68 x 0.32 / n) is what an honest interval gives.

Run: .venv/bin/python benchmarks/noise.py [--seeds 40] [--no-timing] [--no-coverage]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.archive.metadata import noise_values  # noqa: E402
from pipeline.nav.calibration import NOISE_CHUNK  # noqa: E402
from pipeline.nav.noise import NoiseAccumulator, analyse_noise  # noqa: E402
from pipeline.sim.config import SimConfig  # noqa: E402
from pipeline.sim.record import simulate_record  # noqa: E402

SHORT = SimConfig(duration_s=600.0, gyro_quantization_urad=0.21, accel_quantization_mps=3.6e-5)
LONG = SimConfig(duration_s=200_000.0, rate_hz=1.0, arw_dpsh=0.002,
                 gyro_bias_instability_dph=0.1, gyro_bias_rw_dph_per_sqrt_h=0.2, vrw_mpsh=0.0035,
                 accel_bias_instability_ug=5.0, accel_bias_rw_ug_per_sqrt_h=10.0,
                 flicker_tau_min_s=1.0, temp_noise_c=0.0)
#: (configuration, key stem, truth) scored per term.
CASES = (
    (SHORT, "gyro_quantization_{a}_urad", 0.21),
    (SHORT, "gyro_arw_{a}_dpsh", 0.01),
    (SHORT, "accel_quantization_{a}_mps", 3.6e-5),
    (SHORT, "accel_vrw_{a}_mpsph", 0.03),
    (LONG, "gyro_bias_instability_{a}_dph", 0.1),
    (LONG, "gyro_rrw_{a}_dphpsh", 0.2),
    (LONG, "accel_bias_instability_{a}_ug", 5.0),
    (LONG, "accel_rrw_{a}_ugpsh", 10.0),
)


def timing() -> None:
    import allantools

    load = os.getloadavg()
    n, rate = 11_520_000, 400.0
    rng = np.random.default_rng(1)
    gyro = rng.standard_normal((n, 3)) * 2.9e-7 + 7.3e-5 / rate
    acc = rng.standard_normal((n, 3)) * 2.5e-5 + 9.81 / rate
    analyse_noise(gyro[:4000], acc[:4000], 1.0 / rate)  # numba compile / cache load
    best = cpu = math.inf
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        an = analyse_noise(gyro, acc, 1.0 / rate)
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    t0 = time.perf_counter()
    allantools.oadev(gyro[:, 0] * rate, rate=rate, data_type="freq", taus=an.allan.taus_s)
    one = time.perf_counter() - t0
    print(f"6 axes x {n:,} samples ({n / rate / 3600:.0f} h at {rate:g} Hz), "
          f"{len(an.allan.taus_s)} octave taus up to {an.max_tau_s:g} s")
    chunked = math.inf
    for _ in range(2):  # as the process stage feeds it (pipeline.nav.calibration.NOISE_CHUNK)
        t0 = time.perf_counter()
        acc_n = NoiseAccumulator(1.0 / rate, n)
        for a in range(0, n, NOISE_CHUNK):
            acc_n.update(gyro[a:a + NOISE_CHUNK], acc[a:a + NOISE_CHUNK])
        acc_n.result()
        chunked = min(chunked, time.perf_counter() - t0)
    print(f"  load average before the run: {load[0]:.2f} (1 min), {load[1]:.2f} (5 min)")
    print(f"  analyse_noise (Allan + fit, 6 axes): {best:.2f} s (best of 3), CPU {cpu:.2f} s "
          f"over {numba.get_num_threads()} threads (wall on an idle machine ~ CPU / threads)")
    print(f"  NoiseAccumulator fed {NOISE_CHUNK:,} samples at a time: {chunked:.2f} s "
          "(best of 2)")
    print(f"  allantools oadev, 1 axis: {one:.2f} s -> 6 axes (x 6): {6 * one:.1f} s; "
          f"ratio {6 * one / best:.0f}x")
    print(f"  {'PASS' if max(best, chunked) <= 2.0 else 'FAIL'}: <= 2 s")


def coverage(n_seeds: int) -> None:
    hits: dict[str, list[bool]] = {stem: [] for _, stem, _ in CASES}
    ratio: dict[str, list[float]] = {stem: [] for _, stem, _ in CASES}
    t0 = time.perf_counter()
    for base in (SHORT, LONG):
        for seed in range(n_seeds):
            rec, _ = simulate_record(dataclasses.replace(base, seed=1000 + seed))
            v = noise_values(analyse_noise(rec.dtheta_rad, rec.dv_mps, rec.period_s))
            for cfg, stem, truth in CASES:
                if cfg is not base:
                    continue
                for a in "xyz":
                    key = stem.format(a=a)
                    if v[f"{key}_resolved"]:
                        hits[stem].append(v[f"{key}_lo"] <= truth <= v[f"{key}_hi"])
                        ratio[stem].append(float(v[key]) / truth)
    print(f"\ncoverage of the 68 % intervals, {n_seeds} records x 3 axes per term "
          f"({time.perf_counter() - t0:.0f} s)")
    print(f"{'term':34s} {'resolved':>8s} {'covered':>8s} {'mean est/truth':>14s} "
          f"{'spread':>7s}")
    for _, stem, _ in CASES:
        h, r = np.array(hits[stem]), np.array(ratio[stem])
        share = h.mean() if len(h) else float("nan")
        print(f"{stem.format(a='*'):34s} {len(h):8d} {100 * share:7.0f}% {r.mean():14.3f} "
              f"{r.std():7.3f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--no-timing", action="store_true")
    ap.add_argument("--no-coverage", action="store_true")
    args = ap.parse_args()
    if not args.no_timing:
        timing()
    if not args.no_coverage:
        coverage(args.seeds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
