"""Monte Carlo of the 24-coefficient fit at three grades (issue 31 §3), with PASS/FAIL.

``benchmarks/accuracy.py --procedure multiposition [N]`` simulates N (default 12) records per
grade preset (navigation, tactical, mems) of the default 18-position sequence over 300 s, with
scale errors of 100-1000 ppm and cross-couplings of 0.2-2 mrad drawn per seed, and fits them
(:func:`pipeline.nav.multiposition.calibrate_error_model`). Per coefficient group: the RMS of
(estimate - truth) / 1 sigma over seeds and coefficients, and the largest |error| / sigma. The
truth is carried into the fit's gauge (the accelerometer triad defines the body). PASS when
every error is within 4 sigma and every group's RMS/sigma within 0.7-1.3 (N = 12 and 3-9
coefficients a group: the RMS is uncertain by about 1/sqrt(2 N k) = 7-12 %).

``--coloured`` adds each grade's coloured terms (:data:`COLOURED`: bias instability and rate
random walk of both triads, the same on every axis) to the same records. Their biases wander,
so each bias is scored against its true value averaged over the static samples the fit used
(the simulator's constant plus the wandering part's mean there, read from the same seed's
record without the coloured terms: they are drawn last and added, so the difference of the two
records is exactly that part), as a static estimate is scored over its own window. Each record
is fitted twice: with the white noise alone (``ColouredTerms()``: the 1 sigma before issue 31's
coloured covariance) and as ``pipeline run`` does (the record's own terms); the table gives
both, PASS/FAIL on the second.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from pipeline.core.site import Site
from pipeline.core.units import DPH_PER_RADPS, MPS2_PER_UG
from pipeline.nav.multiposition import (
    GAUGE_FIXED,
    ColouredTerms,
    calibrate_error_model,
    to_accel_gauge,
)
from pipeline.sim.config import PRESETS
from pipeline.sim.record import simulate_record

GRADES = ("navigation", "tactical", "mems")
RATIO = (0.7, 1.3)
MAX_SIGMAS = 4.0
GROUPS = ("gyro_bias", "gyro_scale", "gyro_cross", "accel_bias", "accel_scale", "accel_cross")
#: Coloured terms per grade (SimConfig fields): gyro bias instability [deg/h] and rate random
#: walk [deg/h/sqrt(h)], accelerometer bias instability [micro-g] and bias random walk
#: [micro-g/sqrt(h)]; the reasons are in benchmarks/README.md (issue 31's section).
COLOURED = {
    "navigation": {"gyro_bias_instability_dph": 0.003, "gyro_bias_rw_dph_per_sqrt_h": 0.003,
                   "accel_bias_instability_ug": 5.0, "accel_bias_rw_ug_per_sqrt_h": 5.0},
    "tactical": {"gyro_bias_instability_dph": 0.5, "gyro_bias_rw_dph_per_sqrt_h": 1.0,
                 "accel_bias_instability_ug": 50.0, "accel_bias_rw_ug_per_sqrt_h": 50.0},
    "mems": {"gyro_bias_instability_dph": 5.0, "gyro_bias_rw_dph_per_sqrt_h": 10.0,
             "accel_bias_instability_ug": 100.0, "accel_bias_rw_ug_per_sqrt_h": 100.0},
}


def _draw(rng: np.random.Generator) -> tuple[tuple[float, ...], tuple[tuple[float, ...], ...]]:
    scale = tuple(float(v) for v in rng.choice([-1, 1], 3) * rng.uniform(100, 1000, 3))
    m = rng.choice([-1, 1], (3, 3)) * rng.uniform(2e-4, 2e-3, (3, 3))
    np.fill_diagonal(m, 0.0)
    return scale, tuple(tuple(float(v) for v in row) for row in m)


def _wandering_means(model, rec, white) -> tuple[np.ndarray, np.ndarray]:
    """The coloured part of the gyro [deg/h] and accelerometer [micro-g] biases averaged over
    the fit's static samples: the record less its white twin, per second of those samples."""
    idx = np.concatenate([np.arange(iv.first, iv.end) for iv in model.sequence.static])
    span = len(idx) * rec.period_s
    g = (rec.dtheta_rad[idx] - white.dtheta_rad[idx]).sum(axis=0) / span
    a = (rec.dv_mps[idx] - white.dv_mps[idx]).sum(axis=0) / span
    return g * DPH_PER_RADPS, a / MPS2_PER_UG


def _z(model, cfg, wander=(0.0, 0.0)) -> dict[str, np.ndarray]:
    """(estimate - truth) / sigma per coefficient group, in the fit's gauge; ``wander``: the
    biases' coloured part over the fit's positions (:func:`_wandering_means`)."""
    b = np.array(cfg.gyro_misalign_rad) + np.diag(cfg.gyro_scale_ppm) * 1e-6
    a = np.array(cfg.accel_misalign_rad) + np.diag(cfg.accel_scale_ppm) * 1e-6
    b_g, a_g = to_accel_gauge(b, a)
    zb = (model.gyro_matrix_ppm - b_g * 1e6) / model.gyro_matrix_sigma_ppm
    za = (model.accel_matrix_ppm - a_g * 1e6) / np.where(model.accel_matrix_sigma_ppm > 0,
                                                         model.accel_matrix_sigma_ppm, np.nan)
    off = ~np.eye(3, dtype=bool)
    gauge = np.zeros((3, 3), bool)
    for i, j in GAUGE_FIXED:
        gauge[i, j] = True
    return {
        "gyro_bias": ((model.gyro_bias_dph - cfg.gyro_bias_dph - wander[0])
                      / model.gyro_bias_sigma_dph),
        "gyro_scale": np.diag(zb), "gyro_cross": zb[off],
        "accel_bias": ((model.accel_bias_ug - cfg.accel_bias_ug - wander[1])
                       / model.accel_bias_sigma_ug),
        "accel_scale": np.diag(za), "accel_cross": za[off & ~gauge],
    }


def run_grade(name: str, n_seeds: int, coloured: bool = False) -> bool:
    """One grade's Monte Carlo (``coloured``: with :data:`COLOURED`); prints its table,
    returns PASS."""
    base = PRESETS[name]
    terms = COLOURED[name] if coloured else {}
    zs: dict[str, list[np.ndarray]] = {g: [] for g in GROUPS}
    zw: dict[str, list[np.ndarray]] = {g: [] for g in GROUPS}
    t0 = time.perf_counter()
    for seed in range(n_seeds):
        rng = np.random.default_rng(3100 + seed)
        g_scale, g_mis = _draw(rng)
        a_scale, a_mis = _draw(rng)
        cfg = dataclasses.replace(base, procedure="multiposition", duration_s=300.0,
                                  seed=5 * seed + 2, gyro_scale_ppm=g_scale,
                                  gyro_misalign_rad=g_mis, accel_scale_ppm=a_scale,
                                  accel_misalign_rad=a_mis)
        white, _ = simulate_record(cfg)
        cfg = dataclasses.replace(cfg, **terms)
        rec = simulate_record(cfg)[0] if terms else white
        site = Site(cfg.latitude_deg, cfg.longitude_deg, cfg.height_m, cfg.heading_deg)
        model = calibrate_error_model(rec.dtheta_rad, rec.dv_mps, rec.period_s, site)
        wander = _wandering_means(model, rec, white)
        for g, z in _z(model, cfg, wander).items():
            zs[g].append(np.asarray(z, float))
        if terms:
            plain = calibrate_error_model(rec.dtheta_rad, rec.dv_mps, rec.period_s, site,
                                          coloured=ColouredTerms())
            for g, z in _z(plain, cfg, _wandering_means(plain, rec, white)).items():
                zw[g].append(np.asarray(z, float))
    print(f"\n{name}: {n_seeds} seeds, 300 s, ARW {base.arw_dpsh:g} deg/sqrt(h), VRW "
          f"{base.vrw_mpsh:g} m/s/sqrt(h)"
          + "".join(f", {k} {v:g}" for k, v in terms.items())
          + f" ({time.perf_counter() - t0:.0f} s)")
    print(f"{'group':12s} {'RMS z':>7s} {'max|z|':>7s}"
          + (f"  {'white-only RMS z, max|z|':>26s}" if terms else ""))
    ok_all = True
    for g in GROUPS:
        z = np.concatenate(zs[g])
        rms, worst = float(np.sqrt(np.nanmean(z**2))), float(np.nanmax(np.abs(z)))
        ok = RATIO[0] <= rms <= RATIO[1] and worst <= MAX_SIGMAS
        ok_all &= ok
        line = f"{g:12s} {rms:7.2f} {worst:7.2f}  {'PASS' if ok else 'FAIL'}"
        if terms:
            zp = np.concatenate(zw[g])
            line += f"  {np.sqrt(np.nanmean(zp**2)):12.2f} {np.nanmax(np.abs(zp)):7.2f}"
        print(line)
    return ok_all


def main(n_seeds: int = 12, coloured: bool = False) -> int:
    """Every grade (``coloured``: with :data:`COLOURED`); 0 when all PASS."""
    results = [run_grade(g, n_seeds, coloured) for g in GRADES]
    print("PASS" if all(results) else "FAIL")
    return 0 if all(results) else 1
