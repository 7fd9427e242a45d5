"""The batched strapdown navigator against closed forms and the simulator's truth
(docs/method.md §7).

Records come from the real simulator (noise-free unless stated) and run through the real
compiled kernel; the per-sample reference is the same kernel as plain Python.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pipeline.core.errors import PipelineError
from pipeline.core.site import Position
from pipeline.core.units import DPH_PER_RADPS
from pipeline.nav import strapdown
from pipeline.nav.earth import RATE_RADPS, earth_rate_enu, radii_m
from pipeline.nav.gains import DEFAULT_GAINS, FREE
from pipeline.nav.rotations import attitude_error, dcm_from_quat, dcm_from_rotvec, quat_from_dcm
from pipeline.nav.strapdown import NavConfig, Navigator, NavResult, navigate
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

LAT_DEG = 55.75
LON_DEG = 37.62
H_M = 156.0
LAT = math.radians(LAT_DEG)
LON = math.radians(LON_DEG)


def sim(duration_s: float, bias_dph=(0.0, 0.0, 0.0), heading_deg=0.0, pitch_deg=0.0,
        roll_deg=0.0, accel_ug=(0.0, 0.0, 0.0), arw=0.0, vrw=0.0, seed=1):
    """A simulated stationary record and its truth (noise-free by default)."""
    cfg = SimConfig(duration_s=duration_s, latitude_deg=LAT_DEG, longitude_deg=LON_DEG,
                    height_m=H_M, heading_deg=heading_deg, pitch_deg=pitch_deg,
                    roll_deg=roll_deg, gyro_bias_dph=bias_dph, accel_bias_ug=accel_ug,
                    arw_dpsh=arw, vrw_mpsh=vrw, seed=seed)
    rec, truth = simulate_record(cfg)
    return rec, truth, np.array(truth["C_b_n"])


def run(rec, c0, gains, heading_ref_rad=0.0, reference=False, chunk_samples=None,
        **kw) -> NavResult:
    """navigate() on a simulator record (sensor increments, the default dv_frame); ``kw``
    are the NavConfig's besides the gains."""
    return navigate(rec.dtheta_rad, rec.dv_mps, period_s=rec.period_s,
                    position=Position(LAT, LON, H_M), c_b_n0=c0, heading_ref_rad=heading_ref_rad,
                    config=NavConfig(gains, **kw), reference=reference,
                    chunk_samples=chunk_samples)


def r_mean_m() -> float:
    r_m, r_n = radii_m(LAT)
    return float(math.sqrt(r_m * r_n)) + H_M


@pytest.mark.parametrize("attitude", [(0.0, 0.0, 0.0), (30.0, 3.0, -2.0)])
def test_perfect_imu_stays_at_rest_for_an_hour(attitude):
    # docs/method.md §7: zero-error IMU, exact initial state. The simulator's sensor increments
    # f T are exact; the rotation term a x u / 2 and the half-step nav-frame rotation cancel
    # to O((w T)^2 g), ~1e-12 m/s^2; rounding
    # accumulates to ~1e-9 m/s over 360,000 steps. 1e-6 m/s is the stated criterion.
    rec, _, c0 = sim(3600.0, heading_deg=attitude[0], pitch_deg=attitude[1],
                     roll_deg=attitude[2])
    res = run(rec, c0, FREE.as_array(), heading_ref_rad=math.radians(attitude[0]))
    assert res.time_s[-1] == pytest.approx(3600.0)
    assert np.abs(res.velocity_enu_mps).max() < 1e-6
    # Attitude: a Schuler tilt phi oscillates with V = g phi / nu ~ 8e3 phi, so 1e-6 m/s
    # allows 1.3e-10 rad; the heading (no such bound) accumulates only rounding, ~1e-13.
    assert np.abs(res.attitude_error_rad(c0)).max() < 1e-10
    # Position: |V| < 1e-6 m/s for 3600 s bounds the drift to 3.6e-3 m, i.e. 6e-10 rad.
    assert np.abs(res.lat_rad - LAT).max() < 6e-10
    assert np.abs(res.lon_rad - LON).max() < 6e-10 / math.cos(LAT)


def test_bias_rows_equal_pre_compensated_increments_bit_for_bit():
    # The kernel removes each configuration's bias from the raw increments itself; that must be
    # the same arithmetic as subtracting b T beforehand (same operations, same order).
    rec, _, c0 = sim(120.0)
    t = rec.period_s
    gb = np.array([[2e-6, -3e-6, 4e-6], [0.0, 0.0, 0.0]])
    ab = np.array([[1e-3, -2e-3, 5e-4], [0.0, 0.0, 0.0]])
    inside = run(rec, c0, np.zeros((2, 3)), gyro_bias_radps=gb, accel_bias_mps2=ab)
    before = run(_shifted(rec, gb[0] * t, ab[0] * t), c0, np.zeros((1, 3)))
    np.testing.assert_array_equal(inside.c_b_n[0], before.c_b_n[0])
    np.testing.assert_array_equal(inside.velocity_enu_mps[0], before.velocity_enu_mps[0])


def _shifted(rec, dtheta_shift, dv_shift):
    return dataclasses.replace(rec, dtheta_rad=rec.dtheta_rad - dtheta_shift,
                               dv_mps=rec.dv_mps - dv_shift)


def test_bias_compensation_restores_rest():
    # Subtracting the true biases (gyro and accelerometer) gives the perfect IMU back exactly
    # (the coning/sculling terms are computed after subtraction): same 1e-6 m/s criterion.
    bias_dph = np.array([1.0, -0.8, 1.2])
    accel_ug = np.array([50.0, -30.0, 80.0])
    rec, _, c0 = sim(900.0, bias_dph=tuple(bias_dph), accel_ug=tuple(accel_ug))
    gb = bias_dph / DPH_PER_RADPS
    ab = accel_ug * 9.80665e-6
    res = run(rec, c0, np.zeros((2, 3)), gyro_bias_radps=np.stack([gb, np.zeros(3)]),
              accel_bias_mps2=np.stack([ab, np.zeros(3)]))
    assert np.abs(res.velocity_enu_mps[0]).max() < 1e-6
    # The uncompensated member really moves (a 1 deg/h bias gives metres per second).
    assert np.abs(res.velocity_enu_mps[1]).max() > 1.0


def test_free_north_gyro_bias_schuler_response():
    # +0.1 deg/h on Y, level north: dV_E = R eps_N (1 - cos nu t) -> 2 R eps_N = 6.18 m/s at
    # half a Schuler period. The full navigator also turns the oscillation plane clockwise at
    # the Foucault rate Omega sin L, so (V_E, V_N) = 2 R eps_N (cos a, -sin a), a = Omega sinL t:
    # V_E ~ +6.11 m/s (docs/method.md §7's 6.1). Remaining neglected couplings (heading error via
    # Omega cos L, ~1e-3 relative) justify 1 % on the magnitude and 0.01 rad on the angle.
    r = r_mean_m()
    g = 9.8156  # normal gravity at the site to 1e-4 relative (ratio only enters nu)
    half_period_s = math.pi * math.sqrt(r / g)
    rec, _, c0 = sim(half_period_s + 1.0, bias_dph=(0.0, 0.1, 0.0))
    res = run(rec, c0, FREE.as_array())
    i = int(np.argmin(np.abs(res.time_s - half_period_s)))
    ve, vn = res.velocity_enu_mps[0, i]
    eps_n = 0.1 / DPH_PER_RADPS
    mag = 2.0 * r * eps_n
    angle = RATE_RADPS * math.sin(LAT) * res.time_s[i]
    assert ve == pytest.approx(6.1, abs=0.05)
    assert math.hypot(ve, vn) == pytest.approx(mag, rel=0.01)
    assert math.atan2(-vn, ve) == pytest.approx(angle, abs=0.01)


def test_free_vertical_gyro_bias_heading_rate():
    # +0.1 deg/h on Z: Phi_U' = tanL dV_E / R - eps_U; a Z bias drives dV_E only through the
    # second-order Omega cos L Phi_U coupling (~1e-4 relative over 600 s), so the slope is
    # -0.100 deg/h to 5e-4 deg/h.
    rec, _, c0 = sim(600.0, bias_dph=(0.0, 0.0, 0.1))
    res = run(rec, c0, FREE.as_array())
    phi_u = res.attitude_error_rad(c0)[0, :, 2]
    slope_dph = np.polyfit(res.time_s, phi_u, 1)[0] * DPH_PER_RADPS
    assert slope_dph == pytest.approx(-0.100, abs=5e-4)


def steady(res: NavResult, last_s: float = 10.0) -> slice:
    """The outputs of the last ``last_s`` seconds."""
    n_last = int(round(last_s / (res.time_s[1] - res.time_s[0])))
    return slice(res.velocity_enu_mps.shape[1] - n_last, None)


def test_controlled_steady_state_level_north():
    # Biases (+0.1, -0.2, +0.3) deg/h on X, Y, Z, level north, default gains (settle 46 s):
    # after 150 s the transient is below e^{-0.2 * 140} ~ 1e-12 of the step. Steady state
    # (docs/method.md §3, §7 and §6 item 2): beta_Y = +K2 V_E, beta_X = -K2 V_N, beta_Z = -K3 dH, so
    # (K2 V_E, K2 V_N, K3 dH) = (-0.200, -0.100, -0.300) deg/h. Neglected
    # couplings: 1/(R K2) = 4e-5 relative, Earth rate x steady tilt K1 V/g ~1e-5 rad gives
    # 1.5e-4 deg/h: tolerance 1e-3 deg/h.
    bias_dph = np.array([0.1, -0.2, 0.3])
    rec, _, c0 = sim(150.0, bias_dph=tuple(bias_dph))
    res = run(rec, c0, np.stack([FREE.as_array(), DEFAULT_GAINS.as_array()]))
    k1, k2, k3 = DEFAULT_GAINS.as_array()
    w = steady(res)
    v = res.velocity_enu_mps[1, w].mean(axis=0)
    dh = res.attitude_error_rad(c0)[1, w, 2].mean()
    got = np.array([k2 * v[0], k2 * v[1], k3 * dh]) * DPH_PER_RADPS
    np.testing.assert_allclose(got, [-0.200, -0.100, -0.300], atol=1e-3)
    # The control-rate output is exactly these rates (ENU): w_c = (-K2 V_N, K2 V_E, -K3 dH).
    wc = res.control_rate_radps[1, w].mean(axis=0) * DPH_PER_RADPS
    np.testing.assert_allclose(wc, [-got[1], got[0], -got[2]], atol=1e-6)
    # Exact form (docs/method.md §3): mean C_hat^T (w_ie + w_en + w_c) - C_ref^T w_ie(L) = beta.
    # In steady state C_hat is constant, so the nav-frame rate in body axes equals the
    # measured rate exactly; the residual is the decayed transient: 1e-5 deg/h.
    exact = res.nav_rate_body_radps[1, w].mean(axis=0) - c0.T @ earth_rate_enu(LAT)
    np.testing.assert_allclose(exact * DPH_PER_RADPS, bias_dph, atol=1e-5)
    # The free member carries no control rate.
    assert np.all(res.control_rate_radps[0] == 0.0)


def test_controlled_heading_30_with_tilt_maps_back_through_c_ref():
    # Heading 30 deg, pitch 3, roll -2: the eq. 14 form beta = C_ref^T mean(w_c) recovers the
    # body biases to the neglected couplings (1e-3 relative of the 1 deg/h scale plus the
    # 1.5e-4 deg/h tilt term): 2e-3 deg/h; the exact form to the transient, 1e-5 deg/h.
    heading = math.radians(30.0)
    bias_dph = np.array([0.5, -0.4, 0.3])
    rec, _, c_true = sim(150.0, bias_dph=tuple(bias_dph), heading_deg=30.0, pitch_deg=3.0,
                         roll_deg=-2.0)
    res = run(rec, c_true, DEFAULT_GAINS.as_array(), heading_ref_rad=heading)
    w = steady(res)
    eq14 = c_true.T @ res.control_rate_radps[0, w].mean(axis=0) * DPH_PER_RADPS
    np.testing.assert_allclose(eq14, bias_dph, atol=2e-3)
    exact = res.nav_rate_body_radps[0, w].mean(axis=0) - c_true.T @ earth_rate_enu(LAT)
    np.testing.assert_allclose(exact * DPH_PER_RADPS, bias_dph, atol=1e-5)


def test_batched_call_equals_separate_calls():
    # The batch members share nothing but the input: same arithmetic, identical to the bit.
    rec, _, c0 = sim(120.0, bias_dph=(1.0, -0.8, 1.2), arw=0.01, vrw=0.03)
    both = run(rec, c0, np.stack([FREE.as_array(), DEFAULT_GAINS.as_array()]),
               control_s=np.array([[0.0, 0.0], [10.0, 80.0]]))
    free = run(rec, c0, FREE.as_array(), control_s=np.array([[0.0, 0.0]]))
    ctrl = run(rec, c0, DEFAULT_GAINS.as_array(), control_s=np.array([[10.0, 80.0]]))
    for name in ("c_b_n", "velocity_enu_mps", "lat_rad", "lon_rad", "control_rate_radps",
                 "nav_rate_body_radps"):
        np.testing.assert_array_equal(getattr(both, name)[0], getattr(free, name)[0])
        np.testing.assert_array_equal(getattr(both, name)[1], getattr(ctrl, name)[0])


def test_control_window_and_output_grid():
    # Control from 10 s to 80 s: w_c is zero at outputs before and after (block means over
    # samples wholly outside), non-zero inside; the grid is the end of every 10th sample.
    rec, _, c0 = sim(100.0, bias_dph=(1.0, -0.8, 1.2))
    res = run(rec, c0, DEFAULT_GAINS.as_array(), control_s=np.array([[10.0, 80.0]]))
    np.testing.assert_allclose(res.time_s[:3], [0.1, 0.2, 0.3], rtol=1e-12)
    assert res.c_b_n.shape == (1, 1000, 3, 3)
    wc = np.linalg.norm(res.control_rate_radps[0], axis=-1)
    t = res.time_s
    assert np.all(wc[t <= 10.0 + 1e-9] == 0.0)
    assert np.all(wc[t > 80.0 + 0.1] == 0.0)
    assert np.all(wc[(t > 10.05) & (t < 80.0)] > 0.0)


NAV_FIELDS = ("c_b_n", "velocity_enu_mps", "lat_rad", "lon_rad", "control_rate_radps",
              "nav_rate_body_radps")


def test_compiled_kernel_equals_plain_python_reference_to_rounding():
    # One implementation: the compiled kernel and its py_func perform the same operations; the
    # kernel's fast-math flags (contract, reassoc, nsz, arcp: strapdown.KERNEL_FASTMATH) let
    # LLVM fuse and regroup them, so the outputs differ by rounding only. Bound: each of the
    # N = 2000 steps rounds ~100 operations at eps = 2.2e-16 relative; errors of the
    # attitude and velocity recursions add at most linearly, so |fast - ref| <= N * 100 * eps
    # ~ 4.4e-11 of the scale of what each step adds and rounds: 1 for the rotation matrix and
    # the position [rad]; the velocity increment g T ~ 0.1 m/s for the velocity; K3 x 1 rad
    # (heading term) for the control rate; the Earth rate for the navigation-frame rate. A
    # sign, unit or ordering mistake would be many orders larger.
    rec, _, c0 = sim(20.0, bias_dph=(1.0, -0.8, 1.2), heading_deg=30.0, pitch_deg=3.0,
                     arw=0.01, vrw=0.03, seed=3)
    gains = np.stack([FREE.as_array(), DEFAULT_GAINS.as_array()])
    kw = dict(control_s=np.array([[0.0, 20.0], [2.0, 15.0]]),
              gyro_bias_radps=np.array([[0.0, 0.0, 0.0], [1e-6, -2e-6, 3e-6]]))
    fast = run(rec, c0, gains, heading_ref_rad=math.radians(30.0), **kw)
    ref = run(rec, c0, gains, heading_ref_rad=math.radians(30.0), reference=True, **kw)
    bound = 2000 * 100 * np.finfo(float).eps
    scale = {"c_b_n": 1.0, "lat_rad": 1.0, "lon_rad": 1.0,
             "velocity_enu_mps": 9.81 * rec.period_s,
             "control_rate_radps": float(DEFAULT_GAINS.as_array()[2]) * 1.0,
             "nav_rate_body_radps": RATE_RADPS}
    for name in NAV_FIELDS:
        a, b = getattr(fast, name), getattr(ref, name)
        assert np.max(np.abs(a - b)) <= bound * scale[name], name
        assert np.max(np.abs(b)) > 0.0, name  # the field is exercised


@pytest.mark.parametrize("chunk", [1, 7, 10, 200, 1999])
def test_chunked_navigation_equals_whole_record(chunk):
    # The state carried from chunk to chunk (attitude, velocity, position, the output block
    # under way, the predecessor sample of the coning/sculling terms) is all the recursion
    # has, so any split gives the whole-record outputs to the bit. Chunk 200 puts a boundary
    # exactly on the control switch-on (2 s = sample 200) and 1999 one sample before an
    # output; 7 splits output blocks; 1 is the extreme.
    rec, _, c0 = sim(30.0, bias_dph=(1.0, -0.8, 1.2), heading_deg=30.0, pitch_deg=3.0,
                     arw=0.01, vrw=0.03, seed=4)
    gains = np.stack([FREE.as_array(), DEFAULT_GAINS.as_array()])
    kw = dict(control_s=np.array([[0.0, 0.0], [2.0, 25.0]]),
              gyro_bias_radps=np.array([[0.0, 0.0, 0.0], [1e-6, -2e-6, 3e-6]]),
              heading_ref_rad=math.radians(30.0))
    whole = run(rec, c0, gains, **kw)
    parts = run(rec, c0, gains, chunk_samples=chunk, **kw)
    np.testing.assert_array_equal(parts.time_s, whole.time_s)
    for name in NAV_FIELDS:
        np.testing.assert_array_equal(getattr(parts, name), getattr(whole, name), err_msg=name)


def test_navigator_feeds_of_any_length_give_the_outputs_of_their_samples():
    # Feeding uneven chunks (including an empty one) returns, per feed, exactly the outputs
    # that end inside it: 10 Hz at 100 Hz, so 35 + 0 + 65 + 100 samples give 3, 0, 7, 10.
    rec, _, c0 = sim(3.0, bias_dph=(1.0, -0.8, 1.2), arw=0.01, vrw=0.03)
    nav = Navigator(rec.period_s, Position(LAT, LON, H_M), c0, 0.0,
                    NavConfig(DEFAULT_GAINS.as_array()))
    whole = run(rec, c0, DEFAULT_GAINS.as_array())
    got, start = [], 0
    for n in (35, 0, 65, 100):
        out = nav.feed(rec.dtheta_rad[start:start + n], rec.dv_mps[start:start + n])
        got.append(out)
        start += n
    assert [o.c_b_n.shape[1] for o in got] == [3, 0, 7, 10]
    np.testing.assert_array_equal(np.concatenate([o.c_b_n for o in got], axis=1),
                                  whole.c_b_n[:, :20])
    assert nav.samples_fed == 200


@pytest.mark.parametrize("block", [1, 7, 300])
def test_block_conversions_equal_the_whole_call_bit_for_bit(monkeypatch, block):
    # Attitude errors and quaternions are computed EPOCH_BLOCK outputs at a time to bound
    # their temporaries: the same elementwise operations on slices, so the same bits as the
    # one whole-array call (blocks of 1 and 7 split 300 outputs unevenly; 300 is one block).
    # Random turns of about 1 rad per axis exercise every branch of quat_from_dcm.
    rec, _, c0 = sim(30.0, bias_dph=(1.0, -0.8, 1.2), heading_deg=30.0, arw=0.01, vrw=0.03)
    res = run(rec, c0, np.stack([FREE.as_array(), DEFAULT_GAINS.as_array()]),
              heading_ref_rad=math.radians(30.0))
    rng = np.random.default_rng(3)
    turned = dcm_from_rotvec(rng.normal(size=(2, 300, 3))) @ res.c_b_n
    monkeypatch.setattr(strapdown, "EPOCH_BLOCK", block)
    for c in (res.c_b_n, turned):
        np.testing.assert_array_equal(strapdown.attitude_errors(c, c0), attitude_error(c, c0))
        np.testing.assert_array_equal(strapdown.attitude_errors(c[1], c0),
                                      attitude_error(c[1], c0))
        np.testing.assert_array_equal(strapdown.quaternions(c), quat_from_dcm(c))
    np.testing.assert_array_equal(res.attitude_error_rad(c0, modes=1),
                                  attitude_error(res.c_b_n[1], c0))
    per_epoch = np.broadcast_to(c0, res.c_b_n.shape)
    np.testing.assert_array_equal(res.attitude_error_rad(per_epoch),
                                  attitude_error(res.c_b_n, c0))


def test_coning_compensation_residual_matches_closed_form():
    # Classical coning, half-angle alpha/2, frequency W: q(t) = (cos a/2, 0, sin a/2 cos Wt,
    # sin a/2 sin Wt); body rate (-W (1 - cos a), -W sin a sin Wt, W sin a cos Wt), whose
    # integrals over each sample are the exact gyro increments. Per sample, uncompensated
    # composition of the increments drifts about X by u = W (1 - cos a)(1 - sinc(W T)) T, and
    # the previous-sample term a_{k-1} x a_k / 12 takes off c = sin^2 a sin^2(W T/2) sin(W T)/3
    # (every sample but the first, which has no predecessor). Closed form neglects O(a^2)
    # relative terms (1e-4) and the second-order composition: 1 % tolerance.
    alpha, w_cone, t, n = 0.01, 2.0 * math.pi * 5.0, 0.01, 200

    def quat(time_s):
        z = np.zeros_like(time_s)
        return np.stack([z + math.cos(alpha / 2), z, math.sin(alpha / 2) * np.cos(w_cone * time_s),
                         math.sin(alpha / 2) * np.sin(w_cone * time_s)], axis=-1)

    tk = np.arange(n + 1) * t
    dtheta = np.stack([np.full(n, -w_cone * (1.0 - math.cos(alpha)) * t),
                       math.sin(alpha) * np.diff(np.cos(w_cone * tk)),
                       math.sin(alpha) * np.diff(np.sin(w_cone * tk))], axis=-1)
    c0 = dcm_from_quat(quat(tk[:1]))[0]
    res = navigate(dtheta, np.zeros((n, 3)), period_s=t, position=Position(0.0, 0.0, 0.0),
                   c_b_n0=c0, heading_ref_rad=0.0,
                   config=NavConfig(gains=np.zeros(3), decimation=n))
    # dv = 0: velocity and position stay 0, so the nav-frame rotation is the constant Earth
    # rate, applied from the left; it commutes with the body-side products.
    truth = dcm_from_rotvec(-earth_rate_enu(0.0) * t * n) @ dcm_from_quat(quat(tk[-1:]))[0]
    err = attitude_error(res.c_b_n[0, -1], truth)
    x = w_cone * t
    u = w_cone * (1.0 - math.cos(alpha)) * (1.0 - math.sin(x) / x) * t
    c = math.sin(alpha) ** 2 * math.sin(x / 2) ** 2 * math.sin(x) / 3.0
    assert err[0] == pytest.approx(n * u - (n - 1) * c, rel=0.01)
    # The compensation removes 97 % of the uncompensated drift n u = 5.1e-5 rad.
    assert abs(err[0]) < 0.05 * n * u
    assert np.abs(err[1:]).max() < 1e-8


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        (dict(dv_mps=np.zeros((5, 3))), "dv_mps"),
        (dict(gains=np.zeros((2, 4))), "gains"),
        (dict(c_b_n0=np.eye(2)), "c_b_n0"),
        (dict(control_s=np.array([[5.0, 1.0]])), "control_s"),
        (dict(decimation=0), "decimation"),
        (dict(gyro_bias_radps=np.zeros((3, 3))), "gyro_bias_radps"),
    ],
)
def test_bad_input_names_the_field(kwargs, field):
    args = dict(dtheta_rad=np.zeros((100, 3)), dv_mps=np.zeros((100, 3)), period_s=0.01,
                position=Position(LAT, LON, H_M), c_b_n0=np.eye(3), heading_ref_rad=0.0)
    config = dict(gains=np.zeros((1, 3)))
    for name, value in kwargs.items():
        (config if name in NavConfig.__dataclass_fields__ else args)[name] = value
    with pytest.raises(PipelineError, match=field):
        navigate(**args, config=NavConfig(**config))
