"""Navigator benchmark: free + controlled mode in one call over the paper's 4250 s record.

Prints the time of :func:`pipeline.nav.strapdown.navigate` (both modes, B = 2, 425,000
samples at 100 Hz) beside the per-sample reference, the SAME kernel run as plain Python
(``_kernel.py_func``, timed on a slice and scaled), and python-ins's ``Integrator`` where it is
installed. Also the numba compile time (fresh, uncached) and the cached first-call load.
Ratios only; no asserts on time (docs/design.md §6 target: <= 0.3 s).

    .venv/bin/python benchmarks/navigator.py
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._baselines import best_of as shared_best_of  # noqa: E402
from pipeline.core.site import Position  # noqa: E402
from pipeline.nav import strapdown  # noqa: E402
from pipeline.nav.gains import DEFAULT_GAINS, FREE  # noqa: E402
from pipeline.nav.strapdown import NavConfig, navigate  # noqa: E402
from pipeline.sim.config import PRESETS  # noqa: E402
from pipeline.sim.record import simulate_record  # noqa: E402

REF_SLICE = 5000  # samples for the plain-Python reference (scaled to the full record)


def best_of(fn, repeat: int) -> tuple[float, float]:
    """(best, median) wall time [s] of ``fn()`` over ``repeat`` runs."""
    best, times, _ = shared_best_of(repeat, fn)
    return best, statistics.median(times)


def main() -> None:
    cfg = PRESETS["paper"]
    t0 = time.perf_counter()
    rec, truth = simulate_record(cfg)
    print(f"simulated {len(rec)} samples ({cfg.duration_s:g} s at {cfg.rate_hz:g} Hz) "
          f"in {time.perf_counter() - t0:.2f} s")
    lat, lon = math.radians(cfg.latitude_deg), math.radians(cfg.longitude_deg)
    c0 = np.array(truth["C_b_n"])
    gains = np.stack([FREE.as_array(), DEFAULT_GAINS.as_array()])
    control = np.array([[0.0, 0.0], [0.0, 60.0]])

    def run(dtheta, dv, reference=False):
        return navigate(dtheta, dv, period_s=rec.period_s,
                        position=Position(lat, lon, cfg.height_m), c_b_n0=c0, heading_ref_rad=0.0,
                        config=NavConfig(gains=gains, control_s=control), reference=reference)

    # Compile cost: cached load (first call in this process) and a fresh uncached compile.
    t0 = time.perf_counter()
    run(rec.dtheta_rad[:100], rec.dv_mps[:100])
    first_call = time.perf_counter() - t0
    fresh = numba.njit(cache=False)(strapdown._kernel.py_func)
    saved = strapdown._kernel
    strapdown._kernel = fresh
    t0 = time.perf_counter()
    run(rec.dtheta_rad[:100], rec.dv_mps[:100])
    compile_s = time.perf_counter() - t0
    strapdown._kernel = saved
    print(f"numba: first call (cache load or compile) {first_call:.2f} s; "
          f"fresh compile without cache {compile_s:.2f} s")

    n = len(rec)
    best, median = best_of(lambda: run(rec.dtheta_rad, rec.dv_mps), repeat=5)
    print(f"navigate, free + controlled (B=2), {n} samples: best {best:.3f} s, "
          f"median {median:.3f} s (target <= 0.3 s)")

    sl = slice(0, REF_SLICE)
    t0 = time.perf_counter()
    ref = run(rec.dtheta_rad[sl], rec.dv_mps[sl], reference=True)
    ref_slice_s = time.perf_counter() - t0
    fast = run(rec.dtheta_rad[sl], rec.dv_mps[sl])
    d_att = np.abs(fast.attitude_error_rad(ref.c_b_n)).max()
    d_vel = np.abs(fast.velocity_enu_mps - ref.velocity_enu_mps).max()
    print(f"compiled vs plain-Python kernel on the slice: max attitude difference "
          f"{d_att:.1e} rad, max velocity difference {d_vel:.1e} m/s")
    ref_full_s = ref_slice_s * n / REF_SLICE
    print(f"per-sample reference (same kernel, plain Python): {ref_slice_s:.2f} s for "
          f"{REF_SLICE} samples, SCALED x{n / REF_SLICE:g} to {ref_full_s:.1f} s for {n}")
    print(f"ratio reference / navigate: {ref_full_s / best:.0f}x")

    try:
        import pyins  # noqa: F401
    except ImportError:
        print("python-ins Integrator: skipped (python-ins is not installed)")
    else:
        print("python-ins Integrator: installed but not wired in this benchmark (skipped)")


if __name__ == "__main__":
    main()
