"""Disturbed seconds of a multi-position record, pose by pose (pipeline/nav/pose_motion.py), on
the simulator's 18-position sequence of a MEMS unit (ARW 0.3 deg/sqrt(h), gyro biases of
200 deg/h, accelerometer biases of 5 mg)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pipeline.nav.motion import FALSE_ALARM_PER_BLOCK, detect_motion_sums
from pipeline.nav.pose_motion import attitude_steps, pose_motion_sums
from pipeline.nav.sequence_detect import detect_sequence_sums
from pipeline.sim.config import PRESETS
from pipeline.sim.record import simulate_record

#: A sway inside one pose: a rate about body X of 180 deg/h amplitude (ten times the unit's 1-s
#: rate noise of 18 deg/h an axis; a tilt of 0.16 deg) over one 20-s period: from one second to
#: the next it changes by at most 57 deg/h, below the step test of the sequence detection (4.6
#: times the 25 deg/h noise of such a difference), so only its pose's medians reveal it.
SWAY_DPH, SWAY_S = 180.0, 20.0


@pytest.fixture(scope="module")
def record():
    cfg = dataclasses.replace(PRESETS["mems"], procedure="multiposition", duration_s=900.0,
                              seed=11)
    rec, _truth = simulate_record(cfg)
    return rec


def _sums(dth: np.ndarray, dv: np.ndarray, per: int) -> tuple[np.ndarray, np.ndarray]:
    k = len(dth) // per
    return (dth[: k * per].reshape(k, per, 3).sum(axis=1),
            dv[: k * per].reshape(k, per, 3).sum(axis=1))


def test_a_still_unit_is_quiet_in_every_pose_and_a_creep_inside_one_is_found(record) -> None:
    per = int(round(1.0 / record.period_s))
    sums = _sums(record.dtheta_rad, record.dv_mps, per)
    seq = detect_sequence_sums(*sums, period_s=record.period_s, per_block=per)
    assert len(seq.static) == 18 and seq.turns == 17
    clean = pose_motion_sums(*sums, seq, period_s=record.period_s)
    static = int(np.count_nonzero(clean.pose >= 0))
    # the false alarms of the test (1e-4 a block): over ~650 static seconds (694 s less the
    # rotations' neighbouring seconds) 0.07 expected, so at most 1 (a Poisson probability of
    # 2e-3 of more); the rotations never count as still
    assert static > 600 and clean.disturbed_blocks <= 1
    assert static * FALSE_ALARM_PER_BLOCK < 0.1
    assert not clean.quiet[clean.pose < 0].any()
    # against the whole record's medians instead, nearly every second is disturbed
    whole = detect_motion_sums(*sums, period_s=record.period_s,
                               n_samples=len(record.dtheta_rad))
    assert whole.quiet_fraction < 0.2

    # the sway, in the middle of pose 8 (38 s long)
    pose = seq.static[8]
    n = int(SWAY_S / record.period_s)
    start = (pose.first + pose.end - n) // 2 // per * per
    t_s = np.arange(n) * record.period_s
    rate_dph = SWAY_DPH * np.sin(2.0 * math.pi * t_s / SWAY_S)
    dth = record.dtheta_rad.copy()
    dth[start:start + n, 0] += np.radians(rate_dph / 3600.0) * record.period_s
    sums = _sums(dth, record.dv_mps, per)
    seq = detect_sequence_sums(*sums, period_s=record.period_s, per_block=per)
    found = pose_motion_sums(*sums, seq, period_s=record.period_s)
    blocks = np.arange(start // per, (start + n) // per)
    block_rate = np.abs(rate_dph.reshape(-1, per).mean(axis=1))
    # every second whose mean sway exceeds 150 deg/h (the threshold of ~100 deg/h plus 2.8
    # sd of the noise) is disturbed, and the sway makes at least half of its seconds so
    assert not found.quiet[blocks[block_rate > 150.0]].any()
    assert np.count_nonzero(~found.quiet[blocks]) >= 10
    # every other second as before (the pose's median is that of its still seconds)
    others = np.ones(len(found.quiet), bool)
    others[blocks] = False
    assert np.count_nonzero(found.quiet[others] != clean.quiet[others]) <= 2


@pytest.fixture(scope="module")
def still_record():
    cfg = dataclasses.replace(PRESETS["mems"], duration_s=600.0, seed=5)
    rec, _truth = simulate_record(cfg)
    return rec


def test_a_still_unit_stands_in_one_attitude_and_a_settling_step_is_found(still_record) -> None:
    # A MEMS unit standing still (simulated, one pose, 600 s) whose still seconds are cut into
    # 20 runs by disturbed seconds: on no axis does a run's mean specific force move beyond
    # what the noise allows (19 comparisons per axis at 1e-4 each: 0.006 expected false
    # attitudes over the three axes). Then the unit settles by 0.02 deg about body X after
    # the 300th second, during a disturbed one, as a parked vehicle does: the Y accelerometer
    # sees g sin(0.02 deg) = 349 ug, Z 1 - cos of it (6e-8 g, nothing), X nothing; only Y
    # stands in two attitudes. The first run after the step (29 s) is what is compared with
    # the 290 still seconds before it: the noise of that difference is s sqrt(1/29 + 1/290)
    # (63 ug for this unit's s of 322 ug), so the step is found (5.5 sigma; the test's bound
    # is 3.9 sigma, 245 ug) and measured within 3 of those sigmas.
    rec = still_record
    per = int(round(1.0 / rec.period_s))
    dth, dv = _sums(rec.dtheta_rad, rec.dv_mps, per)
    still = np.ones(len(dv), bool)
    still[::30] = False
    clean = attitude_steps(dv, still, period_s=rec.period_s)
    assert clean.attitudes == (1, 1, 1), clean.step_mps2
    tilt_rad = math.radians(0.02)
    g = float(np.linalg.norm(dv.mean(axis=0)))
    moved = dv.copy()
    moved[301:, 1] += g * math.sin(tilt_rad)
    moved[301:, 2] -= g * (1.0 - math.cos(tilt_rad))
    still[300] = False
    steps = attitude_steps(moved, still, period_s=rec.period_s)
    assert steps.attitudes == (1, 2, 1), steps.step_mps2
    assert (steps.pose[301:, 1][still[301:]] == 1).all()
    before, first_run = np.count_nonzero(still[:300]), 29
    assert still[301:301 + first_run].all() and not still[301 + first_run]
    sd_diff = steps.noise_mps2[1] * math.sqrt(1.0 / first_run + 1.0 / before)
    assert steps.step_mps2[1] == pytest.approx(g * math.sin(tilt_rad), abs=3.0 * sd_diff)
