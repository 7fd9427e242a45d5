"""The 24-coefficient fit and the sequence detection on simulated multi-position records.

Truth: the simulator's coefficients carried into the fit's gauge (the accelerometer triad
defines the body) by :func:`to_accel_gauge`, an exact change of frame checked here too. Records
of 300 s (18 positions of ~5 s, 17 turns of 9.5 s): a fit takes a few seconds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.core.site import Site
from pipeline.nav.multiposition import GAUGE_FIXED, calibrate_error_model, to_accel_gauge
from pipeline.nav.sequence_detect import Sequence, detect_sequence, is_multiposition
from pipeline.sim.config import PRESETS
from pipeline.sim.record import simulate_record

DEG = np.pi / 180.0
SMALL = ((0.0, 2e-4, -1e-4), (3e-4, 0.0, 1.5e-4), (-2e-4, 1e-4, 0.0))
#: The issue's large errors: scale factors of 1 %, cross-couplings of 1 deg.
LARGE = ((0.0, DEG, -DEG), (0.5 * DEG, 0.0, -DEG), (-DEG, 0.7 * DEG, 0.0))


def _record(preset: str, seed: int, misalign, scale_ppm: float, duration_s: float = 300.0):
    cfg = dataclasses.replace(
        PRESETS[preset], procedure="multiposition", duration_s=duration_s, seed=seed,
        gyro_scale_ppm=(scale_ppm, -scale_ppm, 0.8 * scale_ppm), gyro_misalign_rad=misalign,
        accel_scale_ppm=(0.5 * scale_ppm, -0.8 * scale_ppm, scale_ppm),
        accel_misalign_rad=misalign)
    rec, truth = simulate_record(cfg)
    site = Site(latitude_deg=cfg.latitude_deg, longitude_deg=cfg.longitude_deg,
                height_m=cfg.height_m, heading_ref_deg=cfg.heading_deg)
    return rec, truth, site


def _z_scores(model, truth) -> np.ndarray:
    """(estimate - truth) / sigma of every coefficient the fit estimates (gauge ones left out)."""
    tr = truth["error_model"]
    b = np.array([[tr[f"gyro_matrix_{i}{j}_ppm"] for j in "xyz"] for i in "xyz"]) * 1e-6
    a = np.array([[tr[f"accel_matrix_{i}{j}_ppm"] for j in "xyz"] for i in "xyz"]) * 1e-6
    b_g, a_g = to_accel_gauge(b, a)
    gauge = np.zeros((3, 3), bool)
    for i, j in GAUGE_FIXED:
        gauge[i, j] = True
        assert model.accel_matrix_ppm[i, j] == 0.0
    parts = [
        (model.gyro_bias_dph - [tr[f"gyro_bias_{i}_dph"] for i in "xyz"])
        / model.gyro_bias_sigma_dph,
        ((model.gyro_matrix_ppm - b_g * 1e6) / model.gyro_matrix_sigma_ppm).ravel(),
        (model.accel_bias_ug - [tr[f"accel_bias_{i}_ug"] for i in "xyz"])
        / model.accel_bias_sigma_ug,
        ((model.accel_matrix_ppm - a_g * 1e6)[~gauge] / model.accel_matrix_sigma_ppm[~gauge]),
    ]
    return np.concatenate(parts)


def test_gauge_change_is_exact():
    """to_accel_gauge gives the same sensor model: (I + A') f' = (I + A) f for f = Q f', the
    same for the gyros, with A' lower-triangular (the identity to rounding, 1e-15)."""
    b, a = np.array(LARGE) + 0.01 * np.eye(3), np.array(LARGE).T - 0.008 * np.eye(3)
    b_g, a_g = to_accel_gauge(b, a)
    assert np.all(a_g[np.triu_indices(3, 1)] == pytest.approx(0.0, abs=1e-15))
    q = np.linalg.solve(np.eye(3) + a, np.eye(3) + a_g)
    assert np.allclose(q @ q.T, np.eye(3), atol=1e-14)
    assert np.allclose((np.eye(3) + b) @ q, np.eye(3) + b_g, atol=1e-15)


@pytest.mark.parametrize("seed", [1, 2])
def test_every_coefficient_within_4_sigma_at_the_default_grade(seed):
    """All 21 estimated coefficients of the default unit within 4 sigma of the truth (a
    normal's 4 sigma is exceeded with probability 6e-5 per coefficient), the whitened
    residual's mean square near 1 (white noise, the model complete), all observable."""
    rec, truth, site = _record("default", seed, SMALL, 300.0)
    model = calibrate_error_model(rec.dtheta_rad, rec.dv_mps, rec.period_s, site)
    z = _z_scores(model, truth)
    assert np.all(np.abs(z) < 4.0), np.round(z, 2)
    assert 0.6 < model.chi2_per_dof < 1.5
    assert model.gyro_matrix_observable.all() and model.accel_matrix_observable.all()
    assert len(model.sequence.static) == 18
    # the compensation leaves each position's force residual within a few sigma of its mean
    # (VRW over the shortest dwell); before it, the 80 ug bias and 300 ppm of g show (> 10x)
    sigma_ug = 0.03 / 60.0 / np.sqrt(4.0) / 9.80665e-6
    assert np.abs(model.residual_after[:, :3]).max() < 6.0 * sigma_ug
    assert np.abs(model.residual_before[:, :3]).max() > 10.0 * sigma_ug


def test_the_accelerometers_quadratic_term_is_fitted_beside_the_24():
    """A quadratic accelerometer term k_i f_i^2 (k = 300, -200, 500 micro-g/g^2, added to the
    simulated increments as k (dv / T)^2 T: the noise's own square adds k sigma_f^2, 1e-5
    micro-g here) is recovered within 4 sigma and the 24 coefficients stay within 4 sigma:
    without it the bias would hold -k at 1 g (hundreds of sigma)."""
    rec, truth, site = _record("default", 6, SMALL, 300.0)
    k_ugpg2 = np.array([300.0, -200.0, 500.0])
    k_si = k_ugpg2 * 9.80665e-6 / 9.80665**2
    dv = rec.dv_mps + k_si * rec.dv_mps**2 / rec.period_s
    model = calibrate_error_model(rec.dtheta_rad, dv, rec.period_s, site)
    assert model.accel_quadratic_observable.all()
    z_k = (model.accel_quadratic_ugpg2 - k_ugpg2) / model.accel_quadratic_sigma_ugpg2
    assert np.all(np.abs(z_k) < 4.0), np.round(z_k, 2)
    assert np.all(model.accel_quadratic_sigma_ugpg2 < 0.1 * np.abs(k_ugpg2))
    z = _z_scores(model, truth)
    assert np.all(np.abs(z) < 4.0), np.round(z, 2)


def test_large_errors_converge_at_mems_grade_without_a_heading():
    """Scale errors of 1 %, cross-couplings of 1 deg, MEMS biases (200 deg/h, 5000 ug) and
    no reference heading (the first position gyrocompassed over the sequence): the fit still
    lands within 4 sigma of every coefficient."""
    rec, truth, site = _record("mems", 4, LARGE, 1e4)
    site = dataclasses.replace(site, heading_ref_deg=None)
    model = calibrate_error_model(rec.dtheta_rad, rec.dv_mps, rec.period_s, site)
    z = _z_scores(model, truth)
    assert np.all(np.abs(z) < 4.0), np.round(z, 2)
    assert model.passes < 12


def test_a_sequence_without_turns_about_z_flags_the_z_column_not_observable():
    """The first nine positions turn about X and Y only: a gyro's response to a rate about Z
    (the column B_xz, B_yz, B_zz) is then seen only through the Earth rate and is reported
    as not observable (NaN), while the rest stays within 4 sigma of the truth. (Nine such
    positions leave one more degenerate direction, between B_xy and A_yx: one of the two is
    dropped too.)"""
    rec, truth, site = _record("default", 3, SMALL, 300.0)
    seq = detect_sequence(rec.dtheta_rad, rec.dv_mps, period_s=rec.period_s)
    sub = Sequence(seq.static[:9], seq.rotations[:8], seq.angle_deg[:8], seq.axis[:8],
                   seq.block_s)
    model = calibrate_error_model(rec.dtheta_rad, rec.dv_mps, rec.period_s, site, sequence=sub)
    assert not model.gyro_matrix_observable[:, 2].any()
    assert np.isnan(model.gyro_matrix_ppm[:, 2]).all()
    assert model.gyro_matrix_observable[0, 0] and model.gyro_matrix_observable[1, 1]
    assert model.gyro_bias_observable.all() and model.accel_bias_observable.all()
    z = _z_scores(model, truth)
    assert np.all(np.abs(z[np.isfinite(z)]) < 4.0)


def test_detection_finds_the_simulated_sequence_and_not_a_static_record():
    """The 18 static intervals lie inside the simulated positions, the 17 rotations measure
    their commanded angle (within 0.1 deg: the Earth rate and the 4 deg/h biases over the
    ~15 s between two intervals reach 0.08 deg),
    and a static record is one position without rotations."""
    rec, truth, _ = _record("tactical", 5, SMALL, 0.0)
    seq = detect_sequence(rec.dtheta_rad, rec.dv_mps, period_s=rec.period_s)
    sim_static = [s for s in truth["sequence"] if s["kind"] == "static"]
    sim_turns = [s for s in truth["sequence"] if s["kind"] == "rotation"]
    assert len(seq.static) == 18 and is_multiposition(seq)
    for found, sim in zip(seq.static, sim_static, strict=True):
        assert sim["start_s"] <= found.start_s < found.end_s <= sim["end_s"]
        assert found.end_s - found.start_s >= 0.5 * (sim["end_s"] - sim["start_s"]) - 2.0
    for angle, axis, sim in zip(seq.angle_deg, seq.axis, sim_turns, strict=True):
        assert angle == pytest.approx(abs(sim["angle_deg"]), abs=0.1)
        assert "XYZ"[axis] == sim["axis"]
    static = dataclasses.replace(PRESETS["default"], duration_s=300.0)
    rec, _ = simulate_record(static)
    seq = detect_sequence(rec.dtheta_rad, rec.dv_mps, period_s=rec.period_s)
    assert len(seq.static) == 1 and not seq.rotations and not is_multiposition(seq)


def test_verification_on_an_independent_record_leaves_only_noise():
    """The model of one record, applied to another record of the same unit (another noise
    seed): each position's residual falls from the unit's errors (80 ug bias, 300 ppm of g;
    0.5 deg/h of scale and cross-coupling times the Earth rate plus 1 deg/h bias) to the
    noise of a position's mean (VRW 0.03 m/s/sqrt(h) and ARW 0.01 deg/sqrt(h) over a ~6 s
    dwell: 21 ug and 0.24 deg/h per axis); the bound 1.5x that noise holds for 54 terms."""
    from pipeline.nav.multiposition import verify_error_model

    rec, _, site = _record("default", 11, SMALL, 300.0)
    other, _, _ = _record("default", 12, SMALL, 300.0)
    model = calibrate_error_model(rec.dtheta_rad, rec.dv_mps, rec.period_s, site)
    check = verify_error_model(other.dtheta_rad, other.dv_mps, other.period_s, site, model)
    force_before, force_after, rate_before, rate_after = check.rms()
    assert force_after < 1.5 * 21.0 and rate_after < 1.5 * 0.24
    assert force_before > 3.0 * force_after and rate_before > 3.0 * rate_after


def test_coloured_sigma_of_the_scale_factors_matches_the_spread_of_accelerometer_flicker():
    """A tactical record's accelerometer scale factors: the same estimate, and its 1 sigma with
    the coloured terms given (bias instability 300 micro-g, bias walk 300 micro-g/sqrt(h))
    against the spread of
    the fit's first-order response to 200 realisations of those terms (the simulator's flicker
    and walk at the record's 100 Hz, their means over the fit's positions taken about their
    mean there, as the fit scores a bias), plus the white part. 200 realisations leave the
    spread uncertain by 1/sqrt(400) = 5 %: the 20 % bound is four of those. The white-only 1
    sigma misses most of it (below 0.7 of the spread: the coloured part, correlated across the
    positions, is what a scalar chi-square inflation does not see)."""
    from pipeline.core.units import MPS2_PER_UG, SQRTS_PER_SQRTH
    from pipeline.nav import multiposition as mp
    from pipeline.nav.coloured import flicker_rate

    rec, _, site = _record("tactical", 4, SMALL, 500.0)
    b, k = 300.0 * MPS2_PER_UG, 300.0 * MPS2_PER_UG / SQRTS_PER_SQRTH
    terms = mp.ColouredTerms(accel_bi_mps2=np.full(3, b), accel_rrw_mps2_sqrts=np.full(3, k))
    own = calibrate_error_model(rec.dtheta_rad, rec.dv_mps, rec.period_s, site, coloured=terms)
    white = calibrate_error_model(rec.dtheta_rad, rec.dv_mps, rec.period_s, site,
                                  coloured=mp.ColouredTerms())
    np.testing.assert_array_equal(own.accel_matrix_ppm, white.accel_matrix_ppm)
    # the fit's linear response at its solution
    prob, _, _ = mp._problem(rec.dtheta_rad, rec.dv_mps, rec.period_s, site, own.sequence)
    free = np.ones(mp._N_MODEL + 3 * len(prob.positions), bool)
    for i, j in GAUGE_FIXED:
        free[15 + 3 * i + j] = False
    _, jac = mp._jacobian(prob, own.theta(len(prob.positions)), own.attitudes_c_b_n, free)
    gain = np.linalg.pinv(jac)  # estimate change per unit of whitened residual
    # realisations: each position's mean force moved by the wandering bias, about its mean
    n, t, reps = len(rec.dv_mps), rec.period_s, 200
    rng = np.random.default_rng(31)
    drift = flicker_rate(rng, n, t, b, mp.FLICKER_TAU_MIN_S, n * t, leading=(reps,))
    drift += np.cumsum(rng.standard_normal((reps, n, 3)), axis=1) * (k * np.sqrt(t))
    means = np.stack([drift[:, p.first:p.end].mean(axis=1) for p in prob.positions], axis=1)
    dwell = np.array([p.end - p.first for p in prob.positions], float)
    means -= np.einsum("p,rpa->ra", dwell / dwell.sum(), means)[:, None]
    sf = np.stack([p.force_sigma_mps2 for p in prob.positions])
    dr = np.zeros((reps, len(jac)))
    dr[:, :3 * len(prob.positions)] = (means / sf).reshape(reps, -1)
    col = [int(np.flatnonzero(np.flatnonzero(free) == 15 + 4 * i)[0]) for i in range(3)]
    response = dr @ gain[col].T  # (reps, 3) [1], the scale factors' coloured error
    spread_ppm = np.sqrt(response.var(axis=0) + np.sum(gain[col] ** 2, axis=1)) * 1e6
    np.testing.assert_allclose(np.diag(own.accel_matrix_sigma_ppm), spread_ppm, rtol=0.2)
    assert np.all(np.diag(white.accel_matrix_sigma_ppm) < 0.7 * spread_ppm)
