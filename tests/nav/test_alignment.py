"""Levelling and gyrocompassing against closed forms and the simulator's truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.core.errors import PipelineError
from pipeline.core.site import Position
from pipeline.core.units import DPH_PER_RADPS, MPS2_PER_UG, RADPSS_PER_DPSH
from pipeline.nav.alignment import (
    EastBiasUnobservableWarning,
    gyrocompass,
    gyrocompass_heading_sigma_rad,
    heading_rad,
    level,
    level_angles,
)
from pipeline.nav.earth import RATE_RADPS
from pipeline.nav.gains import FREE
from pipeline.nav.rotations import euler_from_dcm
from pipeline.nav.strapdown import NavConfig, navigate
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

LAT = math.radians(55.75)
LON = math.radians(37.62)
H_M = 156.0
T_S = 0.01


def sim(duration_s=60.0, heading_deg=0.0, pitch_deg=0.0, roll_deg=0.0, bias_dph=(0, 0, 0),
        accel_ug=(0, 0, 0), arw=0.0, vrw=0.0, seed=1):
    cfg = SimConfig(duration_s=duration_s, latitude_deg=55.75, longitude_deg=37.62,
                    height_m=H_M, heading_deg=heading_deg, pitch_deg=pitch_deg,
                    roll_deg=roll_deg, gyro_bias_dph=bias_dph, accel_bias_ug=accel_ug,
                    arw_dpsh=arw, vrw_mpsh=vrw, seed=seed)
    rec, truth = simulate_record(cfg)
    return rec, truth, np.array(truth["C_b_n"])


def sensor_dv(truth: dict, n: int, accel_ug=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Accelerometer increments at rest built from the truth: (f^b + bias) T every sample."""
    f_b = np.array(truth["specific_force_body_mps2"]) + np.array(accel_ug) * MPS2_PER_UG
    return np.tile(f_b * T_S, (n, 1))


def test_level_recovers_roll_and_pitch_exactly():
    # Perfect accelerometers: the mean specific force is g times C's third row, so levelling
    # inverts it to rounding (1e-12 rad) and takes the heading as given.
    _, truth, c_true = sim(1.0, heading_deg=30.0, pitch_deg=3.0, roll_deg=-2.0)
    c = level(sensor_dv(truth, 100), heading_ref_rad=math.radians(30.0))
    np.testing.assert_allclose(c, c_true, atol=1e-12)


def test_level_puts_accelerometer_bias_into_tilt():
    # Level north with biases b: f = (b_X, b_Y, g + b_Z), so to first order
    # pitch = b_Y / g, roll = -b_X / g; second-order terms are (b/g)^2 ~ 1e-9 relative of
    # 5e-5 rad: 1e-11 rad.
    accel_ug = (50.0, -30.0, 80.0)
    _, truth, _ = sim(1.0)
    g = truth["gravity_mps2"]
    pitch, roll = level_angles(sensor_dv(truth, 100, accel_ug))
    b = np.array(accel_ug) * MPS2_PER_UG
    assert pitch == pytest.approx(b[1] / (g + b[2]), abs=1e-11)
    assert roll == pytest.approx(-b[0] / (g + b[2]), abs=1e-11)


def test_levelled_accelerometer_biases_leave_only_the_earth_rate_leakage():
    # docs/method.md §2 step 1 and §5: levelling puts the horizontal accelerometer biases into the
    # initial tilt, where their specific-force effect cancels; what remains is the leakage
    # through the Earth rate, an ENU gyro error (-Omega sinL da_E/g, -Omega sinL da_N/g,
    # +Omega cosL da_N/g). So a levelled record with accelerometer biases navigates like a
    # levelled record with that gyro error and none: here both reach ~1.8e-2 m/s in 1240 s
    # and agree to second order ((b/g) ~ 5e-6 relative, ~1e-7 m/s): bound 2e-6 m/s. Without
    # levelling (true attitude) the 50 ug alone gives up to 2 (g/nu)(b/g) ~ 0.8 m/s.
    accel_ug = np.array([50.0, -30.0, 80.0])
    rec_a, truth, c_true = sim(1300.0, accel_ug=tuple(accel_ug))
    da = accel_ug * MPS2_PER_UG / truth["gravity_mps2"]
    leak_enu = RATE_RADPS * np.array([-math.sin(LAT) * da[0], -math.sin(LAT) * da[1],
                                      math.cos(LAT) * da[1]])
    rec_b, _, _ = sim(1300.0, bias_dph=tuple(c_true.T @ leak_enu * DPH_PER_RADPS))
    velocities = []
    for rec in (rec_a, rec_b):
        c_lev = level(rec.dv_mps[:6000], heading_ref_rad=0.0)
        nav = rec.slice(slice(6000, None))
        res = navigate(nav.dtheta_rad, nav.dv_mps, period_s=T_S, position=Position(LAT, LON, H_M),
                       c_b_n0=np.stack([c_lev, c_true]), heading_ref_rad=0.0,
                       config=NavConfig(gains=np.stack([FREE.as_array()] * 2)))
        velocities.append(res.velocity_enu_mps)
    v_a, v_b = velocities
    assert np.abs(v_a[0]).max() > 1e-2
    np.testing.assert_allclose(v_a[0], v_b[0], atol=2e-6)
    assert np.abs(v_a[1]).max() > 0.3


def test_level_noise_matches_vrw():
    # White velocity noise VRW over T_a = 60 s: each level angle errs by
    # VRW / sqrt(T_a) / g = 6.6e-6 rad 1 sigma. Over 10 seeds x 2 angles the RMS / sigma of 20
    # normal draws lies in [0.68, 1.32] with 95 % probability: bound [0.6, 1.4].
    vrw_mpsh = 0.03
    sigma = vrw_mpsh / 60.0 / math.sqrt(60.0) / 9.8156
    errs = []
    for seed in range(10):
        rec, _, c_true = sim(60.0, pitch_deg=1.0, roll_deg=-1.0, vrw=vrw_mpsh, seed=seed)
        _, pitch, roll = euler_from_dcm(level(rec.dv_mps, heading_ref_rad=0.0))
        _, p_true, r_true = euler_from_dcm(c_true)
        errs += [pitch - p_true, roll - r_true]
    rms = float(np.sqrt(np.mean(np.square(errs))))
    assert 0.6 * sigma < rms < 1.4 * sigma


def test_gyrocompass_heading_error_is_the_east_bias_over_earth_rate():
    # Mean measured rate in ENU = w_ie + eps; the computed north is its horizontal projection,
    # turned towards east by atan2(eps_E, Omega cos L + eps_N): H_hat - H is minus that
    # (-3.1 deg for 1 deg/h-class biases here). The construction is exact for noise-free
    # increments: 1e-12 rad covers rounding.
    bias_dph = np.array([1.0, -0.8, 1.2])
    rec, _, c_true = sim(60.0, heading_deg=30.0, pitch_deg=3.0, roll_deg=-2.0,
                         bias_dph=tuple(bias_dph))
    with pytest.warns(EastBiasUnobservableWarning, match="east gyro bias"):
        c = gyrocompass(rec.dtheta_rad, rec.dv_mps, lat_rad=LAT)
    eps = c_true @ (bias_dph / DPH_PER_RADPS)
    expected = -math.atan2(eps[0], RATE_RADPS * math.cos(LAT) + eps[1])
    assert heading_rad(c) - math.radians(30.0) == pytest.approx(expected, abs=1e-12)
    # The result is a rotation, and its tilt is the true tilt (perfect accelerometers).
    np.testing.assert_allclose(c @ c.T, np.eye(3), atol=1e-14)
    _, p, r = euler_from_dcm(c)
    assert p == pytest.approx(math.radians(3.0), abs=1e-12)
    assert r == pytest.approx(math.radians(-2.0), abs=1e-12)


def test_gyrocompass_heading_noise_matches_its_sigma():
    # ARW 0.01 deg/sqrt(h) averaged over 60 s: east rate error ARW / sqrt(60 s), heading
    # 1 sigma 9.2e-3 rad (0.5 deg) from gyrocompass_heading_sigma_rad. RMS / sigma of 10
    # normal draws is in [0.57, 1.43] with 95 % probability: bound [0.5, 1.5].
    arw_dpsh = 0.01
    sigma = gyrocompass_heading_sigma_rad(arw_dpsh * RADPSS_PER_DPSH / math.sqrt(60.0), LAT)
    errs = []
    for seed in range(10):
        rec, _, _ = sim(60.0, arw=arw_dpsh, seed=seed)
        c = gyrocompass(rec.dtheta_rad, rec.dv_mps, lat_rad=LAT, warn=False)
        errs.append(math.remainder(heading_rad(c), 2.0 * math.pi))
    rms = float(np.sqrt(np.mean(np.square(errs))))
    assert 0.5 * sigma < rms < 1.5 * sigma


def test_alignment_rejects_unusable_input():
    with pytest.raises(PipelineError, match="dv_mps"):
        level(np.zeros((0, 3)), heading_ref_rad=0.0)
    with pytest.raises(PipelineError, match="dv_mps"):
        level(np.zeros((10, 3)), heading_ref_rad=0.0)
    with pytest.raises(PipelineError, match="dtheta_rad"):
        gyrocompass(np.zeros((10, 2)), np.ones((10, 3)), lat_rad=LAT, warn=False)
    with pytest.raises(PipelineError, match="latitude"):
        gyrocompass(np.ones((10, 3)), np.ones((10, 3)), lat_rad=math.radians(89.0), warn=False)
