"""The shortest multi-position sequence that reaches a stated accuracy (issue 31 §3; the
figures: docs/method.md §8, *The shortest sequence*).

    .venv/bin/python benchmarks/multiposition_shortest.py [--seed N]

The stated accuracy (:data:`TARGET`): every coefficient's 1 sigma within 0.05 deg/h (gyro
biases), 10 ppm (every entry of the gyro and accelerometer matrices) and 10 micro-g
(accelerometer biases), for the simulator's default unit (ARW 0.01 deg/sqrt(h), VRW 0.03
m/s/sqrt(h)) on a turntable at its default profile (10 deg/s, 20 deg/s^2). Candidates
(:data:`CANDIDATES`): the simulator's default 18 positions (``SEQUENCE_18``), its first 13 turns
(14 positions: each axis turned through 360 deg while horizontal, every face up), and 8
positions (each axis turned 180 deg while horizontal). Each is simulated at a range of lengths
with the turntable's exact kinematics (:mod:`pipeline.nav.turntable`), the unit's biases and
matrices and its white noise, and fitted (:func:`pipeline.nav.multiposition.calibrate_error_model`,
its own sequence detection); the fit's 1 sigma is what ``benchmarks/accuracy.py --procedure
multiposition`` checks against the scatter (RMS/sigma 0.7-1.3 at three grades). The default
sequence is also run once through ``pipeline.sim.record.simulate_record`` (the whole simulator:
quantisation, bias walk, temperature) to show that the white-noise records give its 1 sigma.
Not a test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.core.site import Site  # noqa: E402
from pipeline.core.units import DPH_PER_RADPS, MPS2_PER_UG, RAD_PER_DEG  # noqa: E402
from pipeline.nav.multiposition import ErrorModel, calibrate_error_model  # noqa: E402
from pipeline.nav.turntable import (  # noqa: E402
    SEQUENCE_18,
    RateProfile,
    plan_sequence,
    sequence_increments,
)
from pipeline.sim.config import SimConfig  # noqa: E402
from pipeline.sim.record import sensor_matrix, simulate_record  # noqa: E402

#: The stated accuracy: the largest 1 sigma allowed per group, in the record's units.
TARGET = {"gyro_bias_dph": 0.05, "gyro_matrix_ppm": 10.0, "accel_bias_ug": 10.0,
          "accel_matrix_ppm": 10.0}
CANDIDATES: dict[str, tuple[tuple[int, float], ...]] = {
    "18 positions (default)": SEQUENCE_18,
    "14 positions (its first 13 turns)": SEQUENCE_18[:13],
    "8 positions": ((0, 90.0), (0, 90.0), (1, 90.0), (1, 90.0), (0, 90.0), (2, 90.0),
                    (2, 90.0)),
}
DURATIONS_S = (240.0, 300.0, 450.0, 600.0, 900.0, 1200.0, 1800.0, 2400.0)
#: The unit's errors: moderate, of the size the Monte Carlo draws (100-1000 ppm, 0.2-2 mrad).
GYRO_SCALE_PPM = (300.0, -500.0, 800.0)
ACCEL_SCALE_PPM = (-400.0, 600.0, 200.0)
MISALIGN_RAD = ((0.0, 5e-4, -1e-3), (8e-4, 0.0, 3e-4), (-6e-4, 1.2e-3, 0.0))


def _unit() -> SimConfig:
    return dataclasses.replace(SimConfig(), procedure="multiposition",
                               gyro_scale_ppm=GYRO_SCALE_PPM, accel_scale_ppm=ACCEL_SCALE_PPM,
                               gyro_misalign_rad=MISALIGN_RAD, accel_misalign_rad=MISALIGN_RAD)


def simulate(cfg: SimConfig, rotations: tuple[tuple[int, float], ...], duration_s: float,
             seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(dtheta [rad], dv [m/s]) (N, 3) of ``rotations`` filling ``duration_s``: exact
    kinematics through the unit's matrices, plus its biases and white noise."""
    profile = RateProfile(math.radians(cfg.turn_rate_dps), math.radians(cfg.turn_accel_dps2))
    segments = plan_sequence(np.eye(3), rotations, profile, duration_s)
    n, t = int(round(duration_s * cfg.rate_hz)), cfg.period_s
    lat = math.radians(cfg.latitude_deg)
    dth, dv = sequence_increments(segments, profile, n_samples=n, period_s=t, lat_rad=lat,
                                  height_m=cfg.height_m)
    rng = np.random.default_rng(seed)
    m_g = sensor_matrix(cfg.gyro_scale_ppm, cfg.gyro_misalign_rad)
    m_a = sensor_matrix(cfg.accel_scale_ppm, cfg.accel_misalign_rad)
    arw = cfg.arw_dpsh * RAD_PER_DEG / 60.0 * math.sqrt(t)  # rad per sample
    vrw = cfg.vrw_mpsh / 60.0 * math.sqrt(t)  # m/s per sample
    dth = (dth @ m_g.T + np.asarray(cfg.gyro_bias_dph) / DPH_PER_RADPS * t
           + arw * rng.standard_normal((n, 3)))
    dv = (dv @ m_a.T + np.asarray(cfg.accel_bias_ug) * MPS2_PER_UG * t
          + vrw * rng.standard_normal((n, 3)))
    return dth, dv


def worst_sigma(model: ErrorModel) -> dict[str, float]:
    """Largest 1 sigma per group (inf when a coefficient is not observable); the gauge's
    three fixed accelerometer entries (sigma 0) do not count."""
    out = {}
    for key in TARGET:
        name = key.rsplit("_", 1)[0]
        sigma = np.asarray(getattr(model, f"{name}_sigma_{key.rsplit('_', 1)[1]}"), float)
        observable = np.asarray(getattr(model, f"{name}_observable"), bool)
        if not np.all(observable):
            out[key] = math.inf
            continue
        out[key] = float(np.nanmax(sigma))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    cfg = _unit()
    site = Site(cfg.latitude_deg, cfg.longitude_deg, cfg.height_m)
    print(f"unit: ARW {cfg.arw_dpsh} deg/sqrt(h), VRW {cfg.vrw_mpsh} m/s/sqrt(h), "
          f"{cfg.rate_hz:g} Hz; turns {cfg.turn_rate_dps:g} deg/s, {cfg.turn_accel_dps2:g} "
          f"deg/s²; target 1σ: " + ", ".join(f"{k} {v:g}" for k, v in TARGET.items()) + "\n")
    print("| sequence | length (s) | dwell (s) | gyro bias (deg/h) | gyro matrix (ppm) | "
          "accel bias (µg) | accel matrix (ppm) | meets | fit CPU (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    shortest: dict[str, float] = {}
    profile = RateProfile(math.radians(cfg.turn_rate_dps), math.radians(cfg.turn_accel_dps2))
    for name, rotations in CANDIDATES.items():
        turns_s = sum(profile.duration_s(math.radians(a)) for _, a in rotations)
        for duration in DURATIONS_S:
            dwell = (duration - turns_s) / (len(rotations) + 1)
            if dwell < 4.0:
                continue
            dth, dv = simulate(cfg, rotations, duration, args.seed)
            cpu0 = time.process_time()
            model = calibrate_error_model(dth, dv, cfg.period_s, site)
            cpu = time.process_time() - cpu0
            worst = worst_sigma(model)
            meets = all(worst[k] <= v for k, v in TARGET.items())
            if meets and name not in shortest:
                shortest[name] = duration
            print(f"| {name} | {duration:.0f} | {dwell:.1f} | "
                  + " | ".join("n/o" if math.isinf(worst[k]) else f"{worst[k]:.3g}"
                               for k in TARGET)
                  + f" | {'yes' if meets else 'no'} | {cpu:.1f} |")
    print("\nshortest meeting the target: " + "; ".join(
        f"{k}: {v:.0f} s" for k, v in shortest.items()) if shortest else "none")
    full = dataclasses.replace(cfg, duration_s=300.0, seed=args.seed)
    rec, _ = simulate_record(full)
    whole = worst_sigma(calibrate_error_model(rec.dtheta_rad, rec.dv_mps, rec.period_s, site))
    print("\nthe whole simulator, default sequence, 300 s: largest 1σ "
          + ", ".join(f"{k} {v:.3g}" for k, v in whole.items()))


if __name__ == "__main__":
    main()
