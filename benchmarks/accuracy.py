"""Monte Carlo accuracy of the three estimators (issue 4 targets), printed with PASS/FAIL.

The paper's record: 4250 s at 100 Hz, level, heading north, latitude 55.75 deg, 1 deg/h-class
biases, ARW 0.01 deg/sqrt(h), VRW 0.03 m/s/sqrt(h); >= 20 seeds, 40 by default: the RMS of
N seeds is itself uncertain by 1/sqrt(2N) (16 % at 20, 11 % at 40), so the +-30 % check of the
reported 1 sigma fails by chance on one of the nine axes in about half the runs at 20 seeds and
one in six at 40, with an honest sigma. Per estimator and axis: mean error, RMS error and mean
reported 1 sigma against the simulator's effective bias. Out of sample: estimate on record A,
score the free-inertial speed error over 4250 s on record B of the same unit (same biases,
another noise seed). Run: .venv/bin/python benchmarks/accuracy.py [N]

Coloured noise (issue 13): ``benchmarks/accuracy.py --coloured [N]`` simulates N (default 8)
4 h records with a rate random walk of 0.1 deg/h/sqrt(h) and ARW 0.02 deg/sqrt(h) and scores
each estimate against the true bias averaged over its own window: RMS error over the N x 3
axes against the mean reported 1 sigma, before (white part alone, what the estimators
reported until now) and after (the full budget: coloured terms and floors).

Grades (issue 29): ``benchmarks/accuracy.py --grade navigation|tactical|mems [N]`` runs N
(default 40) still records of the simulator's grade preset (900 s each, its ARW, VRW and
biases; the biases' signs and sizes drawn per seed within 0.8-1.2 of the preset's) through
``calibrate`` and prints, per method and axis, RMS error over mean 1 sigma and the largest
|error| / sigma; PASS when every error is within 4 sigma and every RMS/sigma within 0.7-1.3.
N seeds leave RMS/sigma itself uncertain by 1/sqrt(2N): at N = 12 (20 %) one of the nine
ratios falls outside 0.7-1.3 by chance in most runs with honest sigmas (at N = 40, 11 %: in
about one run in fifteen). Seed k draws the same noise sequences at every grade (scaled by
the preset), so the grades' ratios are not independent draws of each other.

Multi-position (issue 31): ``benchmarks/accuracy.py --procedure multiposition [--coloured] [N]``,
the 24-coefficient fit at the three grades, white or with each grade's coloured terms
(:mod:`benchmarks.accuracy_multiposition`).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.core.site import Site  # noqa: E402
from pipeline.nav.calibration import calibrate  # noqa: E402
from pipeline.nav.gains import DEFAULT_GAINS  # noqa: E402
from pipeline.nav.settings import CalibrationSettings  # noqa: E402
from pipeline.sim.config import PRESETS, SimConfig  # noqa: E402
from pipeline.sim.record import simulate_record  # noqa: E402

TARGET_RMS = {"controlled": 0.16, "direct": 0.09, "traditional": 0.02}
TARGET_RATIO = {"controlled": 7.0, "traditional": 30.0}


def main(n_seeds: int = 40) -> int:
    errs: dict[str, list[np.ndarray]] = {k: [] for k in TARGET_RMS}
    sigs: dict[str, list[np.ndarray]] = {k: [] for k in TARGET_RMS}
    ratios: dict[str, list[float]] = {k: [] for k in TARGET_RATIO}
    t0 = time.perf_counter()
    for seed in range(n_seeds):
        rng = np.random.default_rng(1000 + seed)
        bias = tuple(float(b) for b in rng.choice([-1.0, 1.0], 3) * rng.uniform(0.8, 1.2, 3))
        cfg = SimConfig(duration_s=4250.0, seed=2 * seed + 1, gyro_bias_dph=bias)
        rec, truth = simulate_record(cfg)
        other, _ = simulate_record(SimConfig(duration_s=4250.0, seed=2 * seed + 2,
                                             gyro_bias_dph=bias))
        cal = calibrate(rec.dtheta_rad, rec.dv_mps, period_s=rec.period_s,
                        site=Site(cfg.latitude_deg, cfg.longitude_deg, cfg.height_m, 0.0),
                        settings=CalibrationSettings(align_s=60.0, control_s=60.0,
                                                     gains=DEFAULT_GAINS),
                        other_record=(other.dtheta_rad, other.dv_mps))
        true_b = np.asarray(truth["effective_gyro_bias_dph"])
        for k in TARGET_RMS:
            est = cal.estimates[k]
            errs[k].append(est.bias_dph - true_b)
            sigs[k].append(est.sigma_dph)
        for k in TARGET_RATIO:
            ratios[k].append(cal.verification_other.ratio[k].speed)
        print(f"seed {seed:2d} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    ok_all = True
    print(f"\n{n_seeds} seeds, 4250 s, ARW 0.01 deg/sqrt(h), VRW 0.03 m/s/sqrt(h), "
          "controlled: 60 s of control, default gains; direct: the same 60 s")
    print(f"{'estimator':12s} {'axis':4s} {'mean err':>9s} {'RMS err':>9s} {'mean 1sig':>9s}"
          f" {'sig/RMS':>7s}  [deg/h]")
    for k in TARGET_RMS:
        e, s = np.array(errs[k]), np.array(sigs[k])
        rms, mean_s = np.sqrt(np.mean(e**2, axis=0)), s.mean(axis=0)
        for i, ax in enumerate("XYZ"):
            print(f"{k:12s} {ax:4s} {e[:, i].mean():9.4f} {rms[i]:9.4f} {mean_s[i]:9.4f}"
                  f" {mean_s[i] / rms[i]:7.2f}")
        ok = bool(np.all(rms <= TARGET_RMS[k]))
        ok_all &= ok
        print(f"{'PASS' if ok else 'FAIL'}: {k} RMS <= {TARGET_RMS[k]} deg/h on every axis "
              f"(max {rms.max():.4f})")
        ok = bool(np.all(np.abs(mean_s / rms - 1.0) <= 0.30))
        ok_all &= ok
        print(f"{'PASS' if ok else 'FAIL'}: {k} reported 1 sigma within +-30 % of the RMS "
              f"(ratios {np.round(mean_s / rms, 2).tolist()})")
    for k, target in TARGET_RATIO.items():
        r = np.array(ratios[k])
        med = float(np.median(r))
        ok = med >= target
        ok_all &= ok
        print(f"{'PASS' if ok else 'FAIL'}: out-of-sample speed-error ratio {k} >= {target}: "
              f"median {med:.1f} (min {r.min():.1f}, max {r.max():.1f})")
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0 if ok_all else 1


def coloured(n_seeds: int = 8) -> int:
    """Before/after Monte Carlo of the 1 sigma on records with a rate random walk."""
    errs: dict[str, list[np.ndarray]] = {k: [] for k in TARGET_RMS}
    white: dict[str, list[np.ndarray]] = {k: [] for k in TARGET_RMS}
    full: dict[str, list[np.ndarray]] = {k: [] for k in TARGET_RMS}
    dominant: dict[str, list[str]] = {k: [] for k in TARGET_RMS}
    t0 = time.perf_counter()
    for seed in range(n_seeds):
        cfg = SimConfig(duration_s=4 * 3600.0, seed=100 + seed, arw_dpsh=0.02,
                        gyro_bias_rw_dph_per_sqrt_h=0.1)
        rec, truth = simulate_record(cfg, bias_series=True)
        cal = calibrate(rec.dtheta_rad, rec.dv_mps, period_s=rec.period_s,
                        site=Site(cfg.latitude_deg, cfg.longitude_deg, cfg.height_m, 0.0),
                        settings=CalibrationSettings(gains=DEFAULT_GAINS))
        series = truth["gyro_bias_series_dph"]
        b0 = np.asarray(truth["effective_gyro_bias_dph"])
        for k in TARGET_RMS:
            est = cal.estimates[k]
            i1 = int(round(est.window_start_s / rec.period_s))
            i2 = int(round(est.window_end_s / rec.period_s))
            errs[k].append(est.bias_dph - (b0 + series[i1:i2].mean(axis=0)))
            white[k].append(np.asarray(est.details["sigma_white_dph"]))
            full[k].append(est.sigma_dph)
            dominant[k] += est.details["sigma_dominant"]
        print(f"seed {seed:2d} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"\n{n_seeds} records of 4 h, RRW 0.1 deg/h/sqrt(h), ARW 0.02 deg/sqrt(h); error "
          "against the true bias averaged over each estimate's window")
    print(f"{'estimator':12s} {'RMS err':>8s} {'1sig before':>11s} {'RMS/before':>10s} "
          f"{'1sig after':>10s} {'RMS/after':>9s}  per-axis RMS/after   dominant")
    ok_all = True
    for k in TARGET_RMS:
        e, w, f = np.array(errs[k]), np.array(white[k]), np.array(full[k])
        rms = float(np.sqrt(np.mean(e**2)))
        per_axis = np.sqrt(np.mean(e**2, axis=0)) / f.mean(axis=0)
        counts = {d: dominant[k].count(d) for d in sorted(set(dominant[k]))}
        print(f"{k:12s} {rms:8.4f} {w.mean():11.4f} {rms / w.mean():10.2f} {f.mean():10.4f} "
              f"{rms / f.mean():9.2f}  {np.round(per_axis, 2).tolist()}  {counts}")
        # 8 records x 3 axes: the RMS of 24 errors is uncertain by 1/sqrt(48) = 14 %; 0.6..1.5
        # is ~3 of those either side.
        ok = 0.6 <= rms / f.mean() <= 1.5
        ok_all &= ok
        print(f"{'PASS' if ok else 'FAIL'}: {k} RMS error / reported 1 sigma in 0.6..1.5")
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0 if ok_all else 1


GRADE_RATIO = (0.7, 1.3)
GRADE_MAX_SIGMAS = 4.0


def grade(name: str, n_seeds: int = 40) -> int:
    """Monte Carlo of the three estimators at one grade preset (module docstring)."""
    base = PRESETS[name]
    errs: dict[str, list[np.ndarray]] = {k: [] for k in TARGET_RMS}
    sigs: dict[str, list[np.ndarray]] = {k: [] for k in TARGET_RMS}
    t0 = time.perf_counter()
    for seed in range(n_seeds):
        rng = np.random.default_rng(2000 + seed)
        scale = rng.choice([-1.0, 1.0], 3) * rng.uniform(0.8, 1.2, 3)
        bias = tuple(float(b) for b in np.asarray(base.gyro_bias_dph) * scale)
        cfg = dataclasses.replace(base, seed=3 * seed + 1, gyro_bias_dph=bias)
        rec, truth = simulate_record(cfg)
        cal = calibrate(rec.dtheta_rad, rec.dv_mps, period_s=rec.period_s,
                        site=Site(cfg.latitude_deg, cfg.longitude_deg, cfg.height_m, 0.0),
                        settings=CalibrationSettings(align_s=60.0, control_s=60.0,
                                                     gains=DEFAULT_GAINS))
        true_b = np.asarray(truth["effective_gyro_bias_dph"])
        for k in TARGET_RMS:
            est = cal.estimates[k]
            if est is not None:
                errs[k].append(est.bias_dph - true_b)
                sigs[k].append(est.sigma_dph)
        print(f"seed {seed:2d} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"\n{name}: {n_seeds} seeds, {base.duration_s:g} s, ARW {base.arw_dpsh:g} deg/sqrt(h), "
          f"VRW {base.vrw_mpsh:g} m/s/sqrt(h), gyro biases ~{np.abs(base.gyro_bias_dph).max():g} "
          "deg/h")
    print(f"{'estimator':12s} {'axis':4s} {'RMS err':>9s} {'mean 1sig':>9s} {'RMS/sig':>8s}"
          f" {'max|e|/s':>8s}  [deg/h]")
    ok_all = True
    for k in TARGET_RMS:
        e, s = np.array(errs[k]), np.array(sigs[k])
        if e.size == 0:
            print(f"{k:12s} (no estimate)")
            continue
        rms, mean_s = np.sqrt(np.mean(e**2, axis=0)), s.mean(axis=0)
        worst = np.max(np.abs(e) / s, axis=0)
        for i, ax in enumerate("XYZ"):
            ratio = rms[i] / mean_s[i]
            ok = GRADE_RATIO[0] <= ratio <= GRADE_RATIO[1] and worst[i] <= GRADE_MAX_SIGMAS
            ok_all &= bool(ok)
            print(f"{k:12s} {ax:4s} {rms[i]:9.4f} {mean_s[i]:9.4f} {ratio:8.2f} {worst[i]:8.2f}"
                  f"  {'PASS' if ok else 'FAIL'}")
    print("PASS" if ok_all else "FAIL")
    return 0 if ok_all else 1


if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[1:3] == ["--procedure", "multiposition"]:
        from benchmarks.accuracy_multiposition import main as multiposition

        rest = [a for a in sys.argv[3:] if a != "--coloured"]
        sys.exit(multiposition(int(rest[0]) if rest else 12, "--coloured" in sys.argv[3:]))
    if len(sys.argv) > 1 and sys.argv[1] == "--coloured":
        sys.exit(coloured(int(sys.argv[2]) if len(sys.argv) > 2 else 8))
    if len(sys.argv) > 2 and sys.argv[1] == "--grade":
        sys.exit(grade(sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 40))
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 40))
