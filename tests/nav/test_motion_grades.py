"""Motion detection at every grade of unit: a still unit is never called moved, and no more of
its seconds are called disturbed than the false-alarm rate allows; real motion is found.

Grades (1-s block noise of the rate = ARW [deg/sqrt(h)] x 60 deg/h per axis): the simulator's
presets ``navigation`` (ARW 0.002 deg/sqrt(h), VRW 0.005 m/s/sqrt(h), biases 0.01 deg/h, 20
ug), ``tactical`` (ARW 0.1, VRW 0.05, biases of a few deg/h and a few hundred ug) and ``mems``
(ARW 0.3, VRW 0.2, gyro biases 200 deg/h, accelerometer biases 5 mg), and the issue's
extremes: ARW 1 deg/sqrt(h) (60 deg/h a second), VRW 0.5 m/s/sqrt(h) (850 ug a second), gyro
biases 1000 deg/h and accelerometer biases 10 mg.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.nav.motion import FALSE_ALARM_PER_BLOCK, detect_motion
from pipeline.process.spans import assess_motion_sums
from pipeline.sim.config import PRESETS
from pipeline.sim.record import simulate_record

GRADES = {
    **{grade: PRESETS[grade] for grade in ("navigation", "tactical", "mems")},
    "extreme": dataclasses.replace(PRESETS["mems"], arw_dpsh=1.0, vrw_mpsh=0.5,
                                   gyro_bias_dph=(1000.0, -1000.0, 1000.0),
                                   accel_bias_ug=(10000.0, -10000.0, 10000.0)),
}
DURATION_S = 900.0


def _record(grade: str, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    cfg = dataclasses.replace(GRADES[grade], duration_s=DURATION_S, seed=seed)
    rec, _ = simulate_record(cfg)
    return rec.dtheta_rad.copy(), rec.dv_mps.copy(), rec.period_s


def _sums(x: np.ndarray, per: int) -> np.ndarray:
    k = len(x) // per
    return x[: k * per].reshape(k, per, 3).sum(axis=1)


@pytest.mark.parametrize("grade", GRADES)
def test_a_still_unit_of_any_grade_is_still(grade: str) -> None:
    flagged = 0
    for seed in (1, 2, 3):
        dth, dv, period = _record(grade, seed)
        per = int(round(1.0 / period))
        report, moved = assess_motion_sums(_sums(dth, per), _sums(dv, per), period_s=period,
                                           n_samples=len(dth))
        assert moved is None, f"{grade}: {moved}"
        flagged += int(np.count_nonzero(~report.quiet))
    # 2700 still seconds at a false-alarm rate of at most 1e-4 expect 0.27 flagged; 3 or more
    # has a Poisson probability of 0.3 % (the rate is lower than 1e-4 for these units)
    assert flagged <= 2, f"{grade}: {flagged} of 2700 still seconds called disturbed"
    assert FALSE_ALARM_PER_BLOCK * 2700 < 1


#: The tilt injected: 0.1 deg in one second (360 deg/h over that second), back 10 s later; at
#: the extreme grade (60 deg/h of 1-s noise a axis, a threshold near 300 deg/h) 0.2 deg.
TILT_DEG = {"navigation": 0.1, "tactical": 0.1, "mems": 0.1, "extreme": 0.2}


def _tilt_and_back(dth: np.ndarray, period: float, start_s: float, tilt_deg: float) -> None:
    """``tilt_deg`` about X in 1 s (half-sine rate), held 10 s, back in 1 s."""
    n = int(round(1.0 / period))
    profile = np.sin(np.pi * np.arange(n) / n)
    angle = np.deg2rad(tilt_deg) * profile / profile.sum()
    k0 = int(start_s / period)
    dth[k0:k0 + n, 0] += angle
    dth[k0 + 11 * n:k0 + 12 * n, 0] -= angle


@pytest.mark.parametrize("grade", GRADES)
def test_real_motion_is_found_at_every_grade(grade: str) -> None:
    dth, dv, period = _record(grade, 7)
    # a tilt and back: found while it happens (a 0.1 deg tilt held moves the specific force by
    # only 1750 ug, below the 5000 ug floor)
    _tilt_and_back(dth, period, 100.0, TILT_DEG[grade])
    # a bump: 0.1 m/s^2 (10,200 ug) along Y for 2 s at 400 s
    dv[int(400 / period):int(402 / period), 1] += 0.1 * period
    # a rotation: 10 deg about Z in 10 s at 600 s (3600 deg/h)
    dth[int(600 / period):int(610 / period), 2] += np.deg2rad(10.0) / (10.0 / period)
    report = detect_motion(dth, dv, period_s=period)
    # the sensitivity the noise allows, stated by the report: below the tilt's rate
    assert report.rate_threshold_dph < TILT_DEG[grade] * 3600.0 * 0.85
    bad = set(np.flatnonzero(~report.quiet).tolist())
    assert {100, 111} <= bad, f"{grade}: tilt not found ({report.rate_threshold_dph} deg/h)"
    assert {400, 401} <= bad, f"{grade}: bump not found ({report.force_threshold_ug} ug)"
    assert set(range(600, 610)) <= bad, f"{grade}: rotation not found"
    expected = {99, 100, 101, 110, 111, 112, 399, 400, 401, 402} | set(range(599, 611))
    assert bad <= expected, f"{grade}: still seconds flagged: {sorted(bad - expected)}"
