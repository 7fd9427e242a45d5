"""The three estimators against the simulator's truth, closed forms and their own sigma."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.core.site import Position
from pipeline.core.units import DPH_PER_RADPS, RADPSS_PER_DPSH
from pipeline.nav.alignment import level
from pipeline.nav.earth import gravity_mps2
from pipeline.nav.estimators import (
    MAX_FIT_EPOCHS,
    FitSettings,
    LoopErrorModel,
    controlled_estimate,
    direct_estimate,
    fit_epoch_outputs,
    free_residuals,
    predict_controlled,
    traditional_estimate,
    traditional_first_pass,
)
from pipeline.nav.gains import DEFAULT_GAINS
from pipeline.nav.strapdown import NavConfig, nav_result, navigate
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

LAT = math.radians(55.75)
LON = math.radians(37.62)
H_M = 156.0
ARW = np.full(3, 0.01 * RADPSS_PER_DPSH)
VRW = np.full(3, 0.03 / 60.0)
NA = 6000  # 60 s of alignment at 100 Hz


def _controlled(cfg: SimConfig, control_s: float = 60.0):
    """Controlled and direct estimates, the noise model at the simulator's ARW/VRW."""
    rec, truth = simulate_record(cfg)
    heading = math.radians(cfg.heading_deg)
    c_ref = level(rec.dv_mps[:NA], heading_ref_rad=heading)
    arw = np.full(3, cfg.arw_dpsh * RADPSS_PER_DPSH)
    vrw = np.full(3, cfg.vrw_mpsh / 60.0)
    model = LoopErrorModel(DEFAULT_GAINS.as_array(), lat_rad=LAT, height_m=H_M, c_ref=c_ref,
                           arw_radpss=arw, vrw_mpss=vrw)
    direct = direct_estimate(rec.dtheta_rad, period_s=rec.period_s, c_ref=c_ref, lat_rad=LAT,
                             window_s=(60.0, 60.0 + control_s), arw_radpss=ARW)
    pred = predict_controlled(model, control_nav_s=(0.0, control_s),
                              bias_guess_radps=direct.bias_dph / DPH_PER_RADPS)
    nav = navigate(rec.dtheta_rad[NA:], rec.dv_mps[NA:], period_s=rec.period_s,
                   position=Position(LAT, LON, H_M), c_b_n0=c_ref, heading_ref_rad=heading,
                   config=NavConfig(gains=DEFAULT_GAINS.as_array(),
                                    control_s=np.array([[0.0, control_s]])))
    est = controlled_estimate(nav.time_s, nav.nav_rate_body_radps[0], nav.velocity_enu_mps[0],
                              nav.attitude_error_rad(c_ref)[0, :, 2], c_ref=c_ref, lat_rad=LAT,
                              height_m=H_M, gains=tuple(DEFAULT_GAINS.as_array()),
                              window_nav_s=pred.window_nav_s, model=model, nav_start_s=60.0)
    return est, direct, pred, np.asarray(truth["effective_gyro_bias_dph"])


def test_controlled_steady_state_signs_method_s7() -> None:
    # docs/method.md §7: biases (+0.1, -0.2, +0.3) deg/h, level north, no noise: steady
    # (K2 V_E, K2 V_N, K3 dH) = (-0.200, -0.100, -0.300) deg/h, and both forms give the bias.
    cfg = SimConfig(duration_s=360.0, gyro_bias_dph=(0.1, -0.2, 0.3), arw_dpsh=0.0,
                    vrw_mpsh=0.0, accel_bias_ug=(0.0, 0.0, 0.0))
    est, _, _, truth = _controlled(cfg, control_s=300.0)
    # Noise-free: the window starts where the transient has died (the predicted residual is
    # the whole cost); what is left is the eq. 14 form's neglect of tan/Coriolis terms
    # (~1e-3 of 0.3 deg/h).
    np.testing.assert_allclose(est.bias_dph, truth, atol=2e-3)
    np.testing.assert_allclose(est.details["eq14_bias_dph"], truth, atol=2e-3)
    k2 = DEFAULT_GAINS.k2_per_m
    rec, _ = simulate_record(cfg)
    c_ref = level(rec.dv_mps[:NA], heading_ref_rad=0.0)
    nav = navigate(rec.dtheta_rad[NA:], rec.dv_mps[NA:], period_s=rec.period_s,
                   position=Position(LAT, LON, H_M), c_b_n0=c_ref, heading_ref_rad=0.0,
                   config=NavConfig(gains=DEFAULT_GAINS.as_array()))
    v = nav.velocity_enu_mps[0, -1]
    dh = nav.attitude_error_rad(c_ref)[0, -1, 2]
    steady = np.array([k2 * v[0], k2 * v[1], DEFAULT_GAINS.k3_per_s * dh]) * DPH_PER_RADPS
    # 1/R beside K2 = 4.1e-3 is a 4e-5 relative effect; 2e-3 deg/h covers it.
    np.testing.assert_allclose(steady, [-0.200, -0.100, -0.300], atol=2e-3)


def _controlled_from_start(cfg: SimConfig, start_s: float, model_noise: bool):
    """Controlled estimate over nav [start_s, 60] s of a 60 s control span (the window forced
    early, inside the loop's transient), the model at the simulator's noise (or none)."""
    rec, truth = simulate_record(cfg)
    c_ref = level(rec.dv_mps[:NA], heading_ref_rad=0.0)
    scale = 1.0 if model_noise else 0.0
    model = LoopErrorModel(DEFAULT_GAINS.as_array(), lat_rad=LAT, height_m=H_M, c_ref=c_ref,
                           arw_radpss=np.full(3, cfg.arw_dpsh * RADPSS_PER_DPSH * scale),
                           vrw_mpss=np.full(3, cfg.vrw_mpsh / 60.0 * scale))
    nav = navigate(rec.dtheta_rad[NA:], rec.dv_mps[NA:], period_s=rec.period_s,
                   position=Position(LAT, LON, H_M), c_b_n0=c_ref, heading_ref_rad=0.0,
                   config=NavConfig(gains=DEFAULT_GAINS.as_array(),
                                    control_s=np.array([[0.0, 60.0]])))
    est = controlled_estimate(nav.time_s, nav.nav_rate_body_radps[0], nav.velocity_enu_mps[0],
                              nav.attitude_error_rad(c_ref)[0, :, 2], c_ref=c_ref, lat_rad=LAT,
                              height_m=H_M, gains=tuple(DEFAULT_GAINS.as_array()),
                              window_nav_s=(start_s, 60.0), model=model, nav_start_s=60.0)
    return est, np.asarray(truth["effective_gyro_bias_dph"])


def test_controlled_transient_undone_against_the_navigator() -> None:
    # No noise, a tactical unit's biases (3, -2, 4 deg/h), the window from the start of
    # control: the navigator's window mean is off by the loop's transient, 5-20 % of each bias
    # (the tilt and heading the loop builds to cancel it, over 60 s), and the linear model's
    # (I + T)^-1 takes it back to the bias. The navigator is the full nonlinear strapdown, the
    # model a linearisation: what is left is second order in the attitude errors (~1e-4 rad,
    # so ~1e-4 of the bias; measured 1e-4 deg/h): 1e-3 deg/h.
    cfg = SimConfig(duration_s=130.0, gyro_bias_dph=(3.0, -2.0, 4.0), arw_dpsh=0.0,
                    vrw_mpsh=0.0, accel_bias_ug=(0.0, 0.0, 0.0))
    est, truth = _controlled_from_start(cfg, 0.0, model_noise=False)
    raw = est.bias_dph - np.asarray(est.details["transient_correction_dph"])
    assert np.all(np.abs(raw - truth) > 0.05 * np.abs(truth))  # the transient is there
    np.testing.assert_allclose(est.bias_dph, truth, atol=1e-3)
    np.testing.assert_allclose(est.running_bias_dph[-1], est.bias_dph, atol=1e-9)
    # The running estimate from a window of 10 s on is undone as well (its windows end on
    # whole navigator outputs, the model's on its 1-s grid: measured 9e-4 deg/h).
    np.testing.assert_allclose(est.running_bias_dph[9:], np.broadcast_to(truth, (51, 3)),
                               atol=3e-3)


def test_controlled_sigma_from_an_early_window_agrees_with_scatter() -> None:
    # A tactical unit (ARW 0.1 deg/sqrt(h), VRW 0.05 m/s/sqrt(h), biases 3, -2, 4 deg/h), the
    # window from the start of control (issue 29: there the loop's transient, not in the
    # sigma, made the east error 1.4x its sigma). 16 seeds x 3 axes = 48 normalised errors:
    # their RMS lies within (0.75, 1.25) of 1 with ~99 % probability (chi^2 of 48 dof, sd of the RMS
    # 1/sqrt(96) = 0.10), the X axis alone (16 values, sd 0.18) within (0.55, 1.45).
    z = []
    for seed in range(16):
        cfg = SimConfig(duration_s=130.0, seed=500 + seed, arw_dpsh=0.1, vrw_mpsh=0.05,
                        gyro_bias_dph=(3.0, -2.0, 4.0), accel_bias_ug=(0.0, 0.0, 0.0))
        est, truth = _controlled_from_start(cfg, 0.0, model_noise=True)
        z.append((est.bias_dph - truth) / est.sigma_dph)
    zz = np.array(z)
    assert 0.75 < float(np.sqrt(np.mean(zz**2))) < 1.25
    assert 0.55 < float(np.sqrt(np.mean(zz[:, 0] ** 2))) < 1.45


def test_direct_estimate_closed_form() -> None:
    # No noise: mean(gyro) - C^T w_ie is the effective bias to float precision; sigma is
    # ARW / sqrt(W) exactly.
    cfg = SimConfig(duration_s=120.0, arw_dpsh=0.0, vrw_mpsh=0.0, heading_deg=30.0,
                    pitch_deg=2.0, roll_deg=-3.0)
    rec, truth = simulate_record(cfg)
    c_true = np.asarray(truth["C_b_n"])
    est = direct_estimate(rec.dtheta_rad, period_s=rec.period_s, c_ref=c_true, lat_rad=LAT,
                          window_s=(60.0, 120.0), arw_radpss=ARW)
    np.testing.assert_allclose(est.bias_dph, truth["effective_gyro_bias_dph"], atol=1e-9)
    np.testing.assert_allclose(est.sigma_dph, 0.01 * 60 / math.sqrt(60.0), rtol=1e-12)
    assert est.running_time_s[0] == pytest.approx(61.0) and len(est.running_time_s) == 60


def test_loop_sigma_matches_closed_form_accel_term() -> None:
    # Gyro noise off: the controlled window sigma of the horizontal axes is the K2 dV loop's
    # accelerometer term VRW sqrt(omega0 / (2 zeta)) / (g W) for W >> the loop's memory
    # (docs/method.md §5); the heading axis sees no accel noise.
    model = LoopErrorModel(DEFAULT_GAINS.as_array(), lat_rad=LAT, height_m=H_M, c_ref=np.eye(3),
                           arw_radpss=np.zeros(3), vrw_mpss=VRW)
    pred = predict_controlled(model, control_nav_s=(0.0, 300.0), bias_guess_radps=np.zeros(3),
                              start_s=60.0)
    om, zeta = DEFAULT_GAINS.omega0_radps, DEFAULT_GAINS.zeta
    closed = VRW[0] * math.sqrt(om / (2 * zeta)) / (float(gravity_mps2(LAT, H_M)) * 240.0)
    # Differences: site g and R vs nominal in omega0 (< 0.5 %), Coriolis coupling (~1e-4).
    np.testing.assert_allclose(pred.sigma_dph[:2], closed * DPH_PER_RADPS, rtol=0.02)
    assert pred.sigma_dph[2] < 1e-3 * pred.sigma_dph[0]


@pytest.mark.parametrize("heading_deg,pitch_deg,roll_deg", [(0.0, 0.0, 0.0), (30.0, 3.0, -2.0)])
def test_controlled_and_direct_recover_truth(heading_deg: float, pitch_deg: float,
                                             roll_deg: float) -> None:
    # Within 4 of their own sigma (the controlled estimate's transient undone).
    cfg = SimConfig(duration_s=120.0, seed=11, heading_deg=heading_deg, pitch_deg=pitch_deg,
                    roll_deg=roll_deg)
    est, direct, _, truth = _controlled(cfg)
    assert np.all(np.abs(est.bias_dph - truth) < 4 * est.sigma_dph)
    assert np.all(np.abs(direct.bias_dph - truth) < 4 * direct.sigma_dph)
    # The sigma is the record's: 0.06-0.2 deg/h for 60 s of control at these noise levels.
    assert np.all((est.sigma_dph > 0.06) & (est.sigma_dph < 0.2))


def test_reported_sigma_agrees_with_scatter_over_seeds() -> None:
    # 8 seeds: the sample RMS of 8 errors is within a factor (0.5, 1.6) of the true sigma with
    # ~97 % probability per axis (chi^2 with 8 dof); pooling the 3 axes (24 values) tightens it
    # to (0.65, 1.4).
    errs_c, errs_d = [], []
    for seed in range(8):
        est, direct, _, truth = _controlled(SimConfig(duration_s=120.0, seed=100 + seed))
        errs_c.append((est.bias_dph - truth) / est.sigma_dph)
        errs_d.append((direct.bias_dph - truth) / direct.sigma_dph)
    for errs in (errs_c, errs_d):
        rms = float(np.sqrt(np.mean(np.square(errs))))
        assert 0.65 < rms < 1.4


@pytest.mark.parametrize("bias_scale", [1.0, 10.0])
def test_traditional_converges_and_recovers_truth(bias_scale: float) -> None:
    # 600 s of free navigation; 3 Gauss-Newton passes. At 10 deg/h the first pass is off by
    # ~1 % (nonlinear regime), the iterated fit converges (last step << sigma) and recovers
    # the truth within 4 sigma.
    b = (bias_scale, -0.8 * bias_scale, 1.2 * bias_scale)
    cfg = SimConfig(duration_s=660.0, seed=5, gyro_bias_dph=b, heading_deg=30.0,
                    pitch_deg=2.0, roll_deg=1.0)
    rec, truth = simulate_record(cfg)
    c_ref = level(rec.dv_mps[:NA], heading_ref_rad=math.radians(30.0))
    est = traditional_estimate(rec.dtheta_rad[NA:], rec.dv_mps[NA:], period_s=rec.period_s,
                               position=Position(LAT, LON, H_M), c_ref=c_ref,
                               heading_ref_rad=math.radians(30.0), arw_radpss=ARW, vrw_mpss=VRW,
                               nav_start_s=60.0)
    true_b = np.asarray(truth["effective_gyro_bias_dph"])
    assert est.details["converged"]
    assert np.all(np.abs(est.bias_dph - true_b) < 4 * est.sigma_dph)
    # Free-inertial 600 s: ~0.03 deg/h, above the ARW limit 0.01/sqrt(600/3600) = 0.024.
    assert np.all((est.sigma_dph > 0.02) & (est.sigma_dph < 0.05))
    # Running estimate ends at the final estimate (same normal equations).
    np.testing.assert_allclose(est.running_bias_dph[-1], est.bias_dph, atol=1e-6)


def test_fit_epochs_are_seconds_up_to_the_cap_then_whole_seconds() -> None:
    # 10 outputs a second at 100 Hz (decimation 10): one second an epoch up to MAX_FIT_EPOCHS
    # seconds, then the fewest whole seconds that keep the epochs within the cap.
    per_s = 100 * 1  # samples a second
    assert fit_epoch_outputs(MAX_FIT_EPOCHS * per_s, 0.01, 10) == 10
    assert fit_epoch_outputs((MAX_FIT_EPOCHS + 1) * per_s, 0.01, 10) == 20
    assert fit_epoch_outputs(24 * 3600 * per_s, 0.01, 10) == 30  # a day: 3 s, 28,800 epochs
    assert fit_epoch_outputs(8 * 3600 * 400, 1 / 400, 40) == 10  # 8 h at 400 Hz: 1 s
    for days in (1, 7, 30):  # any length: at most MAX_FIT_EPOCHS epochs
        n = days * 86400 * per_s
        assert n // (10 * fit_epoch_outputs(n, 0.01, 10)) <= MAX_FIT_EPOCHS


def test_traditional_fit_on_coarser_epochs_gives_the_same_estimate() -> None:
    # A record longer than MAX_FIT_EPOCHS seconds is fitted on epochs of whole seconds (the
    # fit's memory bounded at any length). Here 1200 s of navigation on epochs of 10 s
    # (max_epochs=120) against 1 s. The residuals are integrals of the noise, their signal the
    # bias's response over the Schuler (84 min) and Earth periods, so a sample every 10 s
    # carries what every second does: measured over seeds 0-2 the estimates moved by at most
    # 1.2 % of sigma (3 s epochs: 0.6 %) and sigma by 0.2 %. Bounds: 0.1 sigma and 2 %, well
    # clear of those and far below what a lost signal would do (a fit that lost the residuals'
    # information would move by the order of sigma). A disturbed second zeroes the weight of
    # its whole epoch: the same seconds out in both fits.
    cfg = SimConfig(duration_s=1260.0, seed=1, gyro_bias_dph=(0.7, -1.1, 0.4), heading_deg=30.0)
    rec, truth = simulate_record(cfg)
    heading = math.radians(30.0)
    c_ref = level(rec.dv_mps[:NA], heading_ref_rad=heading)
    quiet = np.ones(1200, bool)
    quiet[300:310] = False  # one whole 10-s epoch disturbed
    kw = dict(period_s=rec.period_s, position=Position(LAT, LON, H_M), c_ref=c_ref,
              heading_ref_rad=heading, arw_radpss=ARW, vrw_mpss=VRW, nav_start_s=60.0)
    fine = traditional_estimate(rec.dtheta_rad[NA:], rec.dv_mps[NA:],
                                fit=FitSettings(quiet_s=quiet), **kw)
    coarse = traditional_estimate(rec.dtheta_rad[NA:], rec.dv_mps[NA:],
                                  fit=FitSettings(quiet_s=quiet, max_epochs=120), **kw)
    assert fine.details["epoch_s"] == pytest.approx(1.0)
    assert coarse.details["epoch_s"] == pytest.approx(10.0)
    np.testing.assert_allclose(np.diff(coarse.running_time_s), 10.0)
    assert len(coarse.running_time_s) == 120 and coarse.running_time_s[-1] == pytest.approx(1260.0)
    assert coarse.details["converged"]
    assert np.all(np.abs(coarse.bias_dph - fine.bias_dph) < 0.1 * fine.sigma_dph)
    np.testing.assert_allclose(coarse.sigma_dph, fine.sigma_dph, rtol=0.02)
    true_b = np.asarray(truth["effective_gyro_bias_dph"])
    assert np.all(np.abs(coarse.bias_dph - true_b) < 4 * coarse.sigma_dph)
    np.testing.assert_allclose(coarse.running_bias_dph[-1], coarse.bias_dph, atol=1e-6)


def test_prefix_sum_covariance_matches_realisations_of_the_model() -> None:
    # The traditional fit's sigma: the covariance of r_k = sum_(i<=k) M_i x_i, exact by the
    # forward recursion, against 4000 realisations of the same model (LoopErrorModel.sample):
    # the variances agree within 4 std errors of a variance (sqrt(2 / 4000) = 2.2 % each).
    model = LoopErrorModel((0.0, 0.0, 0.0), lat_rad=LAT, height_m=H_M, c_ref=np.eye(3),
                           arw_radpss=np.full(3, 1e-6), vrw_mpss=np.full(3, 5e-4),
                           tilt0_sigma_rad=1e-5)
    rng = np.random.default_rng(4)
    k_steps, n_real = 120, 4000
    m = rng.standard_normal((k_steps, 5, 8))
    exact = model.prefix_sum_covariance(m)
    x = model.sample(k_steps, n_real, rng)[:, 1:]  # (R, K, 8), x_0 ~ P0
    r = np.cumsum(np.einsum("kjs,rks->rkj", m, x), axis=1)
    for k in (0, 59, k_steps - 1):
        mc = np.var(r[:, k], axis=0)
        np.testing.assert_allclose(mc, np.diagonal(exact[k]), rtol=4 * math.sqrt(2 / n_real))


def test_traditional_first_pass_as_residuals_fed_in_blocks_is_the_same_fit() -> None:
    # The first pass given as its navigator's outputs (NavResult), as the free_residuals of
    # uneven feeds of it (what calibrate keeps, 3 of 19 numbers an output), or run by the fit
    # itself (block by block, residuals per block) is the same Gauss-Newton fit to the bit:
    # the same elementwise operations on the same navigator outputs.
    cfg = SimConfig(duration_s=260.0, seed=9, gyro_bias_dph=(0.7, -1.1, 0.4), heading_deg=30.0)
    rec, _ = simulate_record(cfg)
    heading = math.radians(30.0)
    c_ref = level(rec.dv_mps[:NA], heading_ref_rad=heading)
    dth, dv = rec.dtheta_rad[NA:], rec.dv_mps[NA:]
    kw = dict(period_s=rec.period_s, position=Position(LAT, LON, H_M), c_ref=c_ref,
              heading_ref_rad=heading, arw_radpss=ARW, vrw_mpss=VRW, nav_start_s=60.0)
    nav, n_feed = traditional_first_pass(n_samples=len(dth), period_s=rec.period_s,
                                         position=Position(LAT, LON, H_M), c_ref=c_ref,
                                         heading_ref_rad=heading)
    edges = [0, 3000, 3001, 12_345, n_feed]  # feeds that cut output blocks of 100 samples
    feeds = [nav.feed(dth[a:b], dv[a:b]) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    whole = nav_result(feeds, rec.period_s, nav.config.decimation)
    resid = np.concatenate([free_residuals(f, c_ref) for f in feeds], axis=1)
    assert resid.shape == (6, n_feed // 100, 3)
    runs = [traditional_estimate(dth, dv, first_pass=fp, **kw) for fp in (None, whole, resid)]
    for est in runs[1:]:
        for name in ("bias_dph", "sigma_dph", "running_bias_dph", "running_sigma_dph"):
            assert np.array_equal(getattr(est, name), getattr(runs[0], name),
                                  equal_nan=True), name
