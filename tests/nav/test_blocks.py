"""The chunked record (pipeline.nav.blocks) and calibrate() over it: any block size, the same
calibration; against the whole-array forms of its parts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.core.errors import PipelineError
from pipeline.core.site import Position, Site
from pipeline.core.units import DPH_PER_RADPS
from pipeline.nav.blocks import (
    ArrayBlocks,
    WindowBlocks,
    collect,
    quiet_range,
    rechunk,
)
from pipeline.nav.calibration import Calibration, calibrate
from pipeline.nav.earth import earth_rate_enu
from pipeline.nav.estimators import FitSettings, traditional_estimate
from pipeline.nav.gains import DEFAULT_GAINS
from pipeline.nav.noise import noise_levels
from pipeline.nav.settings import CalibrationSettings
from pipeline.nav.strapdown import NavConfig, navigate
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

LAT = math.radians(45.0)
CFG = SimConfig(duration_s=300.0, seed=14, gyro_bias_dph=(0.7, -1.2, 1.5))
NA = 6000  # 60 s of alignment at 100 Hz
CTRL_END = 12000  # control 60 s after alignment
DISTURBED_S = 150  # one disturbed second: samples 15,000..15,100


@pytest.fixture(scope="module")
def record():
    rec, _ = simulate_record(CFG)
    quiet = np.ones(int(CFG.duration_s), bool)
    quiet[DISTURBED_S] = False
    return rec, quiet


def _calibrate(rec, quiet, block: int | None) -> Calibration:
    return calibrate(ArrayBlocks(rec.dtheta_rad, rec.dv_mps, rec.period_s, block), None,
                     period_s=rec.period_s, site=Site(45.0, heading_ref_deg=CFG.heading_deg),
                     settings=CalibrationSettings(gains=DEFAULT_GAINS), quiet_blocks=quiet)


def test_blocks_windows_and_regrouping_are_the_arrays() -> None:
    x = np.arange(3000.0).reshape(1000, 3)
    y = -x
    src = ArrayBlocks(x, y, 0.01, block_samples=37)
    got = collect(src, 100, 750)
    assert np.array_equal(got[0], x[100:750]) and np.array_equal(got[1], y[100:750])
    win = WindowBlocks(src, 300)
    assert win.n_samples == 700
    assert np.array_equal(collect(win, 10, 20)[0], x[310:320])
    sizes = [len(a) for a, _ in rechunk(src.blocks(), 128)]
    assert sizes == [128] * 7 + [1000 - 7 * 128]
    assert np.array_equal(np.concatenate([a for a, _ in rechunk(src.blocks(), 128)]), x)
    # per-second flags to samples: the tail past the last flag takes its value
    q = quiet_range(np.array([True, False]), 100, 150, 260)
    assert q is not None and not q.any()
    assert quiet_range(np.array([False, True]), 100, 95, 105).tolist() == [False] * 5 + [True] * 5
    with pytest.raises(PipelineError, match="samples 10..2000"):
        list(src.blocks(10, 2000))


# Block sizes that put a boundary exactly on the end of alignment (6000), on the control
# switch-off (12,000 = 3 x 4000), on both edges of the disturbed second (15,000 and 15,100 are
# multiples of 100), and one (977) that shares no boundary with any of them.
@pytest.mark.parametrize("block", [NA, 4000, 100, 977])
def test_calibration_does_not_depend_on_the_block_size(record, block: int) -> None:
    rec, quiet = record
    whole = _calibrate(rec, quiet, None)
    cut = _calibrate(rec, quiet, block)
    # Bit for bit: the navigator carries its state across blocks, the noise accumulator is
    # fed the quiet samples regrouped into the same chunks, the direct sums are cumulated in
    # record order whatever the blocks.
    for m, est in whole.estimates.items():
        other = cut.estimates[m]
        assert est is not None and other is not None
        for name in ("bias_dph", "sigma_dph", "running_bias_dph", "running_sigma_dph"):
            assert np.array_equal(getattr(est, name), getattr(other, name), equal_nan=True), \
                (m, name)
    for name in ("c_b_n", "velocity_enu_mps", "nav_rate_body_radps", "control_rate_radps"):
        assert np.array_equal(getattr(whole.nav, name), getattr(cut.nav, name)), name
    assert np.array_equal(whole.noise_terms.allan.avar, cut.noise_terms.allan.avar)
    assert np.array_equal(whole.c_ref, cut.c_ref)
    assert whole.verification == cut.verification
    assert (whole.earth_rate_dph, whole.gravity_from_accel_mps2) == (
        cut.earth_rate_dph, cut.gravity_from_accel_mps2)


def test_calibration_parts_equal_their_whole_array_forms(record) -> None:
    rec, quiet = record
    cal = _calibrate(rec, quiet, 977)
    # Both navigator modes: the whole-array navigate() of the record after alignment.
    ref = navigate(rec.dtheta_rad[NA:], rec.dv_mps[NA:], period_s=rec.period_s,
                   position=Position(LAT, 0.0, 0.0), c_b_n0=cal.c_ref,
                   heading_ref_rad=math.radians(CFG.heading_deg),
                   config=NavConfig(gains=np.stack([np.zeros(3), DEFAULT_GAINS.as_array()]),
                                    control_s=np.array([[0.0, 0.0], [0.0, 60.0]]), decimation=10))
    assert np.array_equal(ref.c_b_n, cal.nav.c_b_n)
    assert np.array_equal(ref.nav_rate_body_radps, cal.nav.nav_rate_body_radps)
    # Direct: the window's mean rate minus the Earth rate in body axes (numpy reduces along
    # the first axis row by row, the order the blocks are cumulated in: equal bit for bit).
    w_ref = cal.c_ref.T @ earth_rate_enu(LAT)
    seg = rec.dtheta_rad[NA:CTRL_END]
    direct = (seg.sum(axis=0) / (len(seg) * rec.period_s) - w_ref) * DPH_PER_RADPS
    assert np.array_equal(cal.estimates["direct"].bias_dph, direct)
    # Traditional: its first pass run alongside pass 1 of calibrate equals the fit running
    # all its passes itself over the arrays.
    quiet_nav = quiet[60:]
    trad = traditional_estimate(rec.dtheta_rad[NA:], rec.dv_mps[NA:], period_s=rec.period_s,
                                position=Position(LAT, 0.0, 0.0), c_ref=cal.c_ref,
                                heading_ref_rad=math.radians(CFG.heading_deg),
                                arw_radpss=cal.noise.arw_radpss, vrw_mpss=cal.noise.vrw_mpss,
                                nav_start_s=60.0, fit=FitSettings(quiet_s=quiet_nav))
    got = cal.estimates["traditional"]
    assert got is not None
    assert np.array_equal(trad.bias_dph, got.bias_dph)
    assert np.array_equal(trad.running_bias_dph, got.running_bias_dph, equal_nan=True)
    # White levels from the accumulator's Allan variance against the whole-record fully
    # overlapping Allan fit of the quiet samples: equal up to the stride above m = 64, which
    # changes the estimate of those taus by a small fraction of their own scatter. The white
    # level itself is known to ~sqrt(4 / (3 N)) = 0.7 % (N = 29,900 samples) at the shortest
    # tau; 0.1 % is a seventh of that.
    keep = np.repeat(quiet, 100)
    whole = noise_levels(rec.dtheta_rad[keep], rec.dv_mps[keep], rec.period_s)
    np.testing.assert_allclose(cal.noise.arw_radpss, whole.arw_radpss, rtol=1e-3)
    np.testing.assert_allclose(cal.noise.vrw_mpss, whole.vrw_mpss, rtol=1e-3)


def test_a_noise_prefix_adds_its_quiet_seconds_to_the_noise_terms_alone(record) -> None:
    # The calibration of the record's last 200 s with its first 100 s as a noise prefix (a
    # disturbed second in it): the noise terms are those of every quiet sample of the 300 s in
    # record order (to the float reassociation of the chunking, 1e-12), while the levelling,
    # the direct estimate and the Earth-rate sums are the window's alone (those of a
    # calibration without it; the sigmas take the white levels of the longer analysis).
    from pipeline.nav.calibration import NoisePrefix
    from pipeline.nav.noise import analyse_noise

    rec, _ = record
    start = 10_000
    quiet = np.ones(int(CFG.duration_s), bool)
    quiet[50] = False  # in the prefix: samples 5,000..5,100
    win = ArrayBlocks(rec.dtheta_rad[start:], rec.dv_mps[start:], rec.period_s, 977)
    settings = CalibrationSettings(gains=DEFAULT_GAINS)
    site = Site(45.0, heading_ref_deg=CFG.heading_deg)
    prefix = NoisePrefix(ArrayBlocks(rec.dtheta_rad[:start], rec.dv_mps[:start], rec.period_s,
                                     333), quiet[:100])
    with_prefix = calibrate(win, None, period_s=rec.period_s, site=site, settings=settings,
                            quiet_blocks=quiet[100:], noise_prefix=prefix)
    alone = calibrate(win, None, period_s=rec.period_s, site=site, settings=settings,
                      quiet_blocks=quiet[100:])
    keep = np.repeat(quiet, 100)
    want = analyse_noise(rec.dtheta_rad[keep], rec.dv_mps[keep], rec.period_s)
    got = with_prefix.noise_terms
    assert got is not None and got.allan.n_samples == int(keep.sum()) == 29_900
    np.testing.assert_allclose(got.allan.avar, want.allan.avar, rtol=1e-12)
    assert alone.noise_terms is not None and alone.noise_terms.allan.n_samples == 20_000
    assert np.array_equal(with_prefix.c_ref, alone.c_ref)
    assert with_prefix.earth_rate_dph == alone.earth_rate_dph
    direct_w, direct_a = with_prefix.estimates["direct"], alone.estimates["direct"]
    assert direct_w is not None and direct_a is not None
    assert np.array_equal(direct_w.bias_dph, direct_a.bias_dph)
