"""Loop gains <-> (omega0, zeta, tau), docs/method.md §4 defaults, and the loop the navigator
makes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.core.errors import PipelineError
from pipeline.core.site import Position
from pipeline.core.units import DPH_PER_RADPS
from pipeline.nav.earth import gravity_mps2, radii_m
from pipeline.nav.gains import (
    DEFAULT_GAINS,
    FREE,
    LoopGains,
    averaging_window_s,
    gains_from_loop,
    loop_from_gains,
    stack_gains,
)
from pipeline.nav.strapdown import NavConfig, navigate
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

LAT = math.radians(55.75)
LON = math.radians(37.62)
H_M = 156.0


def test_defaults_are_method_section_4():
    # K = (0.40, 4.1e-3, 0.20) is omega0 0.20 rad/s, zeta 1.0, tau 5 s, settled in 46 s.
    # K2 is rounded to two digits, so omega0 = sqrt(g K2) = 0.2005 and zeta = 0.998:
    # tolerance 0.5 % on both; settle ln(1e4)/0.2 = 46.05 s to 0.5 s.
    assert DEFAULT_GAINS == LoopGains(0.40, 4.1e-3, 0.20)
    omega0, zeta, tau = loop_from_gains(DEFAULT_GAINS, lat_rad=LAT, height_m=H_M)
    assert omega0 == pytest.approx(0.20, rel=5e-3)
    assert zeta == pytest.approx(1.0, rel=5e-3)
    assert tau == pytest.approx(5.0, rel=1e-12)
    assert DEFAULT_GAINS.settle_s == pytest.approx(46.0, abs=0.5)
    assert 2.0 * math.pi / DEFAULT_GAINS.omega0_radps == pytest.approx(31.0, abs=0.5)
    # The nominal-g properties agree with the site values to well under 1 %.
    assert DEFAULT_GAINS.omega0_radps == pytest.approx(omega0, rel=1e-3)
    assert DEFAULT_GAINS.zeta == pytest.approx(zeta, rel=1e-3)


def test_free_gains_are_undamped_schuler():
    # K = 0: omega0 is the Schuler frequency sqrt(g/R) (84.4 min), no damping, never settles.
    assert FREE.is_free and not DEFAULT_GAINS.is_free
    assert 2.0 * math.pi / FREE.omega0_radps / 60.0 == pytest.approx(84.4, abs=0.1)
    assert FREE.zeta == 0.0 and math.isinf(FREE.tau_s) and math.isinf(FREE.settle_s)


@pytest.mark.parametrize(("omega0", "zeta", "tau"), [(0.2, 1.0, 5.0), (0.1, 0.7, 20.0),
                                                     (0.5, 0.85, 2.0)])
def test_gains_loop_round_trip(omega0, zeta, tau):
    # Closed forms both ways (K2 = w0^2/g - 1/R, K1 = 2 zeta w0, K3 = 1/tau): exact to
    # rounding, 1e-12 relative.
    gains = gains_from_loop(omega0, zeta, tau, lat_rad=LAT, height_m=H_M)
    r_m, r_n = radii_m(LAT)
    g = float(gravity_mps2(LAT, H_M))
    assert gains.k2_per_m == pytest.approx(omega0**2 / g - 1.0 / (math.sqrt(r_m * r_n) + H_M),
                                           rel=1e-12)
    assert gains.k1_per_s == pytest.approx(2.0 * zeta * omega0, rel=1e-12)
    assert gains.k3_per_s == pytest.approx(1.0 / tau, rel=1e-12)
    back = loop_from_gains(gains, lat_rad=LAT, height_m=H_M)
    np.testing.assert_allclose(back, (omega0, zeta, tau), rtol=1e-12)


def test_method_loop_gives_the_default_gains():
    # (0.20 rad/s, 1.0, 5 s) at 55.75 deg: K2 = 0.04 / 9.8156 = 4.075e-3, which docs/method.md §4
    # rounds to 4.1e-3 (0.6 %); K1 and K3 are exact.
    gains = gains_from_loop(0.20, 1.0, 5.0, lat_rad=LAT, height_m=H_M)
    assert gains.k1_per_s == pytest.approx(0.40, rel=1e-12)
    assert gains.k2_per_m == pytest.approx(4.1e-3, rel=0.01)
    assert gains.k3_per_s == pytest.approx(0.20, rel=1e-12)


def test_settle_time_and_window():
    # settle = ln(1e4) / min(zeta omega0, K3): K3 = 0.05 is the slower loop here.
    gains = gains_from_loop(0.3, 0.7, 20.0, lat_rad=LAT, height_m=H_M)
    assert gains.settle_s == pytest.approx(math.log(1e4) / 0.05, rel=1e-3)
    window = averaging_window_s(DEFAULT_GAINS, control_start_s=60.0, control_end_s=360.0)
    assert window == pytest.approx((60.0 + DEFAULT_GAINS.settle_s, 360.0))
    with pytest.raises(PipelineError, match="settling time"):
        averaging_window_s(DEFAULT_GAINS, control_start_s=0.0, control_end_s=30.0)
    np.testing.assert_array_equal(stack_gains([FREE, DEFAULT_GAINS]),
                                  [[0.0, 0.0, 0.0], [0.40, 4.1e-3, 0.20]])


@pytest.mark.parametrize(("omega0", "zeta"), [(0.3, 0.5), (0.2, 0.7)])
def test_navigator_loop_has_the_designed_dynamics(omega0, zeta):
    # A +1 deg/h Y-gyro bias from t = 0 is a step input to the horizontal loop:
    # V_E'' + 2 zeta omega0 V_E' + omega0^2 V_E = g eps_N, V_E(0) = V_E'(0) = 0. Its step
    # response peaks at pi / omega_d (omega_d = omega0 sqrt(1 - zeta^2)) with overshoot
    # exp(-pi zeta / sqrt(1 - zeta^2)) over the steady V_E = eps_N / (K2 + 1/R). Couplings the
    # second-order model neglects (Earth rate, heading loop) are ~1e-4 relative: overshoot to
    # 1e-3 absolute; the peak is flat, so its time to 0.1 s.
    cfg = SimConfig(duration_s=60.0, gyro_bias_dph=(0.0, 1.0, 0.0), accel_bias_ug=(0, 0, 0),
                    arw_dpsh=0.0, vrw_mpsh=0.0)
    rec, truth = simulate_record(cfg)
    gains = gains_from_loop(omega0, zeta, 5.0, lat_rad=LAT, height_m=H_M)
    res = navigate(rec.dtheta_rad, rec.dv_mps, period_s=rec.period_s,
                   position=Position(LAT, LON, H_M), c_b_n0=np.array(truth["C_b_n"]),
                   heading_ref_rad=0.0,
                   config=NavConfig(gains=gains.as_array(), decimation=1))
    ve = res.velocity_enu_mps[0, :, 0]
    r_m, r_n = radii_m(LAT)
    steady = (1.0 / DPH_PER_RADPS) / (gains.k2_per_m + 1.0 / (math.sqrt(r_m * r_n) + H_M))
    i = int(np.argmax(ve))
    assert res.time_s[i] == pytest.approx(math.pi / (omega0 * math.sqrt(1 - zeta**2)), abs=0.1)
    assert ve[i] / steady - 1.0 == pytest.approx(
        math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=1e-3)


@pytest.mark.parametrize(
    ("args", "field"),
    [((1e-3, 1.0, 5.0), "omega0"), ((0.2, -0.1, 5.0), "zeta"), ((0.2, 1.0, 0.0), "tau")],
)
def test_bad_loop_names_the_field(args, field):
    with pytest.raises(PipelineError, match=field):
        gains_from_loop(*args, lat_rad=LAT, height_m=H_M)
